//! The pipeline (placeholder while written).
pub struct LangGrasp;
pub struct LangGraspBuilder;
pub struct PipelineConfig;
pub struct PipelineEvent;
