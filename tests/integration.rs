//! The integration tests as one test binary (one link instead of one per file): one module per
//! area in `tests/integration/`, helpers in `tests/common/`. Tests that need a process of their
//! own (a process-wide signal or panic hook) are the separate binaries `tests/drone_*.rs`.
//!
//! A new test file goes into `tests/integration/` with a `mod` line below.

mod common;

/// The modules live in `tests/integration/` (an inline module adds its name to the path).
mod integration {
    mod app_use_cases;
    mod bad_input_bounds;
    mod bench_cli;
    mod camera_geometry;
    mod cli_lost_output;
    mod compare_cli;
    mod dagger_cli;
    mod dagger_guided;
    mod dagger_guided_drone;
    mod dagger_oracle_joint;
    mod dagger_person;
    mod dagger_resume_cli;
    mod drone_check_cli;
    mod drone_client;
    mod drone_config;
    mod drone_fly_e2e;
    mod drone_fly_view;
    mod drone_fly_window;
    mod drone_fuzz;
    mod drone_h264;
    mod drone_recovery;
    mod drone_vectors;
    mod emulator_cli;
    mod emulator_flight;
    mod emulator_navdata;
    mod emulator_video;
    mod features_cli;
    mod features_properties;
    mod features_reference;
    mod image_convert;
    mod model_behaviour;
    mod model_cli;
    mod model_dir_atomic;
    mod model_reference;
    mod policy_store;
    mod record_cli;
    mod record_drone_e2e;
    mod record_video;
    mod relabel_cli;
    mod relabel_fast;
    mod session_format;
    mod session_kill;
    mod sim_expert;
    mod sim_fly_cli;
    mod sim_render;
    mod sim_vehicle;
}

/// Every file in `tests/integration/` is a module above: a file without its `mod` line would
/// silently not be compiled.
#[test]
fn every_integration_file_is_a_module() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/integration");
    let root = std::fs::read_to_string(dir.with_extension("rs")).expect("tests/integration.rs");
    for entry in std::fs::read_dir(&dir).expect("tests/integration/") {
        let path = entry.expect("a directory entry").path();
        if path.extension().is_some_and(|e| e == "rs") {
            let name = path.file_stem().unwrap_or_default().to_string_lossy();
            assert!(
                root.contains(&format!("mod {name};")),
                "{} has no `mod {name};` in tests/integration.rs",
                path.display()
            );
        }
    }
}
