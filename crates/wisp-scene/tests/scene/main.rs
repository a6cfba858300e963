//! wisp-scene's integration tests, in one binary (one link instead of five):
//! scene errors, building a `SimSpec`, shapes in scenes, the JSON Schema and
//! the fuzz regressions. Shared helpers are in `support`.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report

mod arrivals;
mod build;
mod errors;
mod fuzz_regressions;
mod morph;
mod orientation;
mod referenced;
mod schema;
mod shapes;
mod support;
