//! Benchmark states shared by the criterion benches.
