//! # langgrasp
//!
//! Language-interactive, part-level robot grasping: the LangGrasp paper
//! (Lin, Wu, Zhang, Min) in Rust. This facade re-exports every crate of the
//! workspace and adds the embedded default ([`session::SimSession`]), the
//! config file ([`config::Config`]), the paper's experiments ([`eval`]) and
//! pictures ([`viz`]).
//!
//! | module | crate |
//! |---|---|
//! | [`core`] | types, traits, the plan, the pipeline |
//! | [`llm`] | intent parsers, fine-tuning data, SU/SO/IG/CQ harness |
//! | [`seg`] | part segmenters |
//! | [`pcl`] | dilation, deprojection, localizers, point-cloud tools |
//! | [`grasp`] | grasp detectors, GraspNet interop |
//! | [`sim`] | the simulated world |

pub use langgrasp_core as core;
pub use langgrasp_grasp as grasp;
pub use langgrasp_llm as llm;
pub use langgrasp_pcl as pcl;
pub use langgrasp_seg as seg;
pub use langgrasp_sim as sim;

pub mod config;
pub mod eval;
pub mod realcam;
pub mod session;
pub mod viz;

pub use crate::core::{Error, LangGrasp, Result};
