//! Middlebury stereo files, in one place for every reader and writer of the workspace:
//! [`calib`] parses `calib.txt` (MiddEval3 / 2014 form), [`pfm`] reads and writes PFM disparity
//! maps (`Pf`, little-endian float32, bottom row first, `inf` = unknown).
//!
//! Each operation has its own error type naming the file and the key or line at fault.

pub mod calib;
pub mod pfm;

pub use calib::{Calib, CalibError};
pub use pfm::{Pfm, PfmError};
