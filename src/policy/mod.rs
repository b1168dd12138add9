//! Policies that steer: a trained model (and, beside it, the human and expert pilots).

pub mod model;

pub use model::{HeadingHold, ModelPolicy};
