//! The use cases: each takes its options (and a callback that hears its progress) and returns
//! a report; nothing here prints or parses a command line (that is `cli/`).
//!
//! - [`bench`]: timings of the hot paths over warm-up and counted runs (`bench`).
//! - [`drone_flight`]: one AR.Drone 2.0 flight (`fly --drone`, `record --drone`).
//! - [`fly_forests`]: flying N simulator forests, each saved as a session (`fly --sim`, DAgger).
//! - [`compare`]: trained models flown through the same forests, each checked against the
//!   simulator settings it was trained in (`compare`).
//! - [`training_set`]: labelled frames gathered from sessions and matrices, and the training
//!   target of a model flown with a heading hold (`train`, DAgger).
//! - [`policy_fit`]: the one fit of a flight policy to labels (`train`, DAgger).
//! - [`video_import`]: footage recorded elsewhere as a session (`record --video`).
//! - [`headings`]: the heading of each frame of a session as its flight's policy saw it.
//! - [`relabel`]: the oracle expert labelling a simulator session (`relabel --expert`).
//! - [`guided`]: the DAgger loop with a person flying and relabelling (`dagger --pilot`).
//! - [`dagger`]: the whole DAgger loop in the simulator, unattended (`dagger --sim`); it flies
//!   and evaluates through [`fly_forests`] and learns the targets of [`training_set`].

pub mod bench;
pub mod compare;
pub mod dagger;
pub mod drone_flight;
pub mod fly_forests;
pub mod guided;
pub mod headings;
pub mod policy_fit;
pub mod relabel;
pub mod training_set;
pub mod video_import;
