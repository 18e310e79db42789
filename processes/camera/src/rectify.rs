//! Rectification maps and bilinear remap.
