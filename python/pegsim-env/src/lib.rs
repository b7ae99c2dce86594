//! pegsim-env: pegsim's in-process game as a learning environment.
//!
//! The pure-Rust part steps the game of `pegsim sim` with any role given to the caller
//! ([`game`]), lays observations out flat ([`layout`]), scores ticks ([`reward`]), steps many
//! games per call ([`batch`]) and draws the scene ([`render`]). With the `python` feature (which
//! maturin turns on: python/pegsim-env/pyproject.toml) it is also the extension module
//! `pegsim_env._native`, under the pure-Python package `pegsim_env` (PettingZoo's
//! `ParallelEnv`, a Gymnasium wrapper, the vectorised API: python/pegsim-env/python/).

pub mod batch;
pub mod game;
pub mod layout;
pub mod render;
pub mod reward;

#[cfg(feature = "python")]
mod python;
