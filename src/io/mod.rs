//! File formats and output plumbing.
pub mod atomic;
pub mod data;
pub mod dump;
pub mod table;
pub mod trace;
