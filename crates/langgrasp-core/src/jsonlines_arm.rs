//! A JSON-lines bridge to any real arm driver. Being written.
