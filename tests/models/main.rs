//! Models: contract checks, datasets, foreign exports, tlog datasets, shared data, tract plans and fusions.
//!
//! One test binary for the group (it links once); each former `tests/<name>.rs` is a module.

mod models_bomb;
mod models_check;
mod models_dataset;
mod models_ensemble;
mod models_foreign;
mod models_shared;
mod models_tlog;
mod nn_fuse_leaky_relu;
mod nn_plan;
