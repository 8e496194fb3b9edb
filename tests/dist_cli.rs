//! A build without the `mpi` feature launched as one of several `mpirun` ranks stops with an
//! error that says how to build with MPI, instead of running N copies of one serial run.
#![cfg(not(feature = "mpi"))]

use std::process::Command;

const EXE: &str = env!("CARGO_BIN_EXE_feasible");
const LATCH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/latch.toml");

#[test]
fn a_build_without_mpi_stops_as_one_of_three_ranks_and_runs_as_one_of_one() {
    let out = Command::new(EXE)
        .args(["plan", LATCH])
        .env("OMPI_COMM_WORLD_SIZE", "3")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("one of 3 mpirun ranks"), "{err}");
    assert!(err.contains("--features mpi"), "{err}");
    let out = Command::new(EXE)
        .args(["plan", LATCH])
        .env("OMPI_COMM_WORLD_SIZE", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
