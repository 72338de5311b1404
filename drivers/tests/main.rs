//! The drivers' tests, one binary (linked once): the serial devices on pseudo-terminals,
//! and the VLP-16 on a real capture.

mod serial;
mod vlp16;
