//! Helpers shared by the end-to-end tests, by purpose: running the CLI (`cli`), reading what
//! it wrote (`read`), the shared configs and inputs (`configs`), the Python clients (`python`).
#![allow(dead_code, unused_imports)]

pub mod cli;
pub mod configs;
pub mod python;
pub mod read;

pub use cli::*;
pub use configs::*;
pub use python::*;
pub use read::*;
