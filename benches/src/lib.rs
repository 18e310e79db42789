//! Criterion benches live in `benches/`; per-kernel benches also sit beside their crates
//! (`robot/benches`, `processes/stereo/benches`).
