//! Rectification bench (placeholder until the rectifier lands).
fn main() {}
