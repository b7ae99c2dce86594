//! The extension module `pegsim_env._native`: [`Batch`](crate::batch::Batch) for Python, over
//! numpy arrays (any C-contiguous buffer of the right type and length), with the GIL released
//! while the games play, so that two Python threads step two batches on two cores.
//!
//! Everything Python-shaped (spaces, dicts of agents, PettingZoo, Gymnasium) is in the
//! pure-Python package around this (python/pegsim-env/python/pegsim_env/); this module only
//! moves arrays in and out of the Rust games.

use std::collections::HashMap;

use pyo3::buffer::{Element, PyBuffer};
use pyo3::exceptions::{PyIndexError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use zerocopy::IntoBytes;

use pegsim_interfaces::{N_ROBOTS, PROTOCOL_VERSION};
use pegsim_world::GameSummary;

use crate::batch::{self, Outputs};
use crate::game::load_scenario;
use crate::reward::Weights;
use crate::{layout, render};

/// A borrowed numpy buffer as a raw slice, to be used with the GIL released. The `PyBuffer`
/// it came from must outlive it (it holds the array's export, so numpy cannot free or resize
/// the memory meanwhile).
struct Raw<T> {
    ptr: *mut T,
    len: usize,
}

// SAFETY: the pointer is only dereferenced inside the `detach` call that the buffers outlive;
// sending it to that closure is what `detach` needs (its `Ungil` bound).
unsafe impl<T> Send for Raw<T> {}

fn raw<T: Element>(buf: &PyBuffer<T>, what: &str, len: usize, write: bool) -> PyResult<Raw<T>> {
    if !buf.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{what}: a C-contiguous array"
        )));
    }
    if write && buf.readonly() {
        return Err(PyValueError::new_err(format!("{what}: a writable array")));
    }
    if buf.item_count() != len {
        return Err(PyValueError::new_err(format!(
            "{what}: {len} values, not {}",
            buf.item_count()
        )));
    }
    Ok(Raw {
        ptr: buf.buf_ptr().cast(),
        len,
    })
}

/// Refuse outputs that share memory with each other or with the actions: each becomes a
/// `&mut` slice while the games play.
fn disjoint(spans: &[(usize, usize, &str)]) -> PyResult<()> {
    for (i, a) in spans.iter().enumerate() {
        for b in &spans[i + 1..] {
            if a.0 < b.1 && b.0 < a.1 {
                return Err(PyValueError::new_err(format!(
                    "{} and {} share memory: pass separate arrays",
                    a.2, b.2
                )));
            }
        }
    }
    Ok(())
}

fn span<T>(r: &Raw<T>, what: &'static str) -> (usize, usize, &'static str) {
    let start = r.ptr as usize;
    (start, start + r.len * std::mem::size_of::<T>(), what)
}

/// N games of one scenario (module doc of `pegsim_env/vector.py` for the arrays).
#[pyclass(module = "pegsim_env._native")]
struct Batch {
    inner: batch::Batch,
}

#[pymethods]
impl Batch {
    /// `scenario`: "paper", a TOML file's path, or TOML text. `seeds`: each slot's first
    /// game. `controlled`: four booleans by robot index (evader, p1, p2, p3), true where the
    /// caller gives the wheels. `rewards`: term name → weight (terms not named are 0).
    #[new]
    #[pyo3(signature = (scenario, seeds, controlled, rewards, autoreset, record=false))]
    fn new(
        scenario: &str,
        seeds: Vec<u64>,
        controlled: [bool; N_ROBOTS],
        rewards: HashMap<String, f64>,
        autoreset: bool,
        record: bool,
    ) -> PyResult<Batch> {
        let scenario = load_scenario(scenario).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let mut weights = Weights::default();
        for (name, w) in &rewards {
            if !weights.set(name, *w) {
                return Err(PyValueError::new_err(format!(
                    "no reward term {name:?}: the terms are {:?}",
                    Weights::NAMES
                )));
            }
        }
        let inner = batch::Batch::new(scenario, seeds, controlled, weights, autoreset, record)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Batch { inner })
    }

    /// Number of games.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Write every game's current observations into `obs` (float64, N·4·OBS_LEN).
    fn observe(&self, obs: PyBuffer<f64>) -> PyResult<()> {
        let o = raw(&obs, "obs", self.inner.len() * N_ROBOTS * layout::LEN, true)?;
        // SAFETY: `obs` is alive, contiguous, writable and of this length (checked by `raw`),
        // and nothing else in this call touches it; the GIL is held.
        let out = unsafe { std::slice::from_raw_parts_mut(o.ptr, o.len) };
        self.inner.observe(out);
        Ok(())
    }

    /// Play one tick of every game, the GIL released: `actions` float64 N·4·2 in, the rest
    /// written (float64 obs N·4·OBS_LEN, float64 rewards N·4, uint8 terminated, truncated and
    /// outcome N each).
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyBuffer<f64>,
        obs: PyBuffer<f64>,
        rewards: PyBuffer<f64>,
        terminated: PyBuffer<u8>,
        truncated: PyBuffer<u8>,
        outcome: PyBuffer<u8>,
    ) -> PyResult<()> {
        let n = self.inner.len();
        let a = raw(&actions, "actions", n * N_ROBOTS * batch::ACTION_LEN, false)?;
        let o = raw(&obs, "obs", n * N_ROBOTS * layout::LEN, true)?;
        let r = raw(&rewards, "rewards", n * N_ROBOTS, true)?;
        let te = raw(&terminated, "terminated", n, true)?;
        let tr = raw(&truncated, "truncated", n, true)?;
        let oc = raw(&outcome, "outcome", n, true)?;
        disjoint(&[
            span(&a, "actions"),
            span(&o, "obs"),
            span(&r, "rewards"),
            span(&te, "terminated"),
            span(&tr, "truncated"),
            span(&oc, "outcome"),
        ])?;
        let inner = &mut self.inner;
        let result = py.detach(move || {
            // Whole `Raw`s into the closure (they are `Send`), not their pointer fields alone.
            let (a, o, r, te, tr, oc) = (a, o, r, te, tr, oc);
            // SAFETY: every buffer is alive for this whole call (the PyBuffers above are dropped
            // after it), contiguous and of its length, the outputs writable (`raw`), and no two
            // overlap (`disjoint`), so the one `&` and five `&mut` slices alias nothing. Another
            // Python thread writing the same arrays meanwhile would race, as it would with any
            // numpy function that releases the GIL.
            let (actions, out) = unsafe {
                (
                    std::slice::from_raw_parts(a.ptr.cast_const(), a.len),
                    Outputs {
                        observations: std::slice::from_raw_parts_mut(o.ptr, o.len),
                        rewards: std::slice::from_raw_parts_mut(r.ptr, r.len),
                        terminated: std::slice::from_raw_parts_mut(te.ptr, te.len),
                        truncated: std::slice::from_raw_parts_mut(tr.ptr, tr.len),
                        outcome: std::slice::from_raw_parts_mut(oc.ptr, oc.len),
                    },
                )
            };
            inner.step(actions, out)
        });
        result.map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Game `i`'s summary, as `pegsim sim --json` prints it (a JSON string).
    fn summary(&self, i: usize) -> PyResult<String> {
        let game = self.game(i)?;
        let summary = GameSummary::from_world(game.world(), "in-process");
        pegsim_world::summary::json_line(&summary).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Game `i`'s current tick.
    fn tick(&self, i: usize) -> PyResult<u64> {
        Ok(self.game(i)?.world().tick())
    }

    /// Game `i`'s seed.
    fn seed(&self, i: usize) -> PyResult<u64> {
        Ok(self.game(i)?.world().seed())
    }

    /// Robot `robot`'s observation in game `i`, as the bytes of the protocol's `Observation`
    /// (docs/layouts.md; `pegsim_agent.Observation.from_buffer_copy` reads them).
    fn observation_bytes<'py>(
        &self,
        py: Python<'py>,
        i: usize,
        robot: usize,
    ) -> PyResult<Bound<'py, PyBytes>> {
        if robot >= N_ROBOTS {
            return Err(PyIndexError::new_err("robot index 0..3"));
        }
        Ok(PyBytes::new(
            py,
            self.game(i)?.observation(robot).as_bytes(),
        ))
    }

    /// Draw game `i` into `out` (uint8, height·width·3, RGB).
    fn render(&self, i: usize, width: usize, height: usize, out: PyBuffer<u8>) -> PyResult<()> {
        let game = self.game(i)?;
        let o = raw(&out, "out", width * height * 3, true)?;
        // SAFETY: as in `observe`.
        let image = unsafe { std::slice::from_raw_parts_mut(o.ptr, o.len) };
        render::draw(game.world(), width, height, image);
        Ok(())
    }

    /// Write game `i` so far as an MCAP file at `path` through pegsim's exporter (`pegsim
    /// export --format mcap`'s); the batch must have been made with `record=True`.
    fn write_mcap(&self, py: Python<'_>, i: usize, path: std::path::PathBuf) -> PyResult<()> {
        let recording = self.game(i)?.recording().ok_or_else(|| {
            PyValueError::new_err("this game is not recorded: make it with record=True")
        })?;
        py.detach(|| pegsim::mcap_export::export_to(&recording, Some(&path)))
            .map_err(|e| PyOSError::new_err(format!("{e:#}")))
    }

    /// The scenario's numbers a Python wrapper needs: max_speed, dt, max_ticks, radius,
    /// sensing_range.
    fn scenario_info(&self) -> PyResult<HashMap<&'static str, f64>> {
        let world = self.game(0)?.world();
        let s = world.scenario();
        Ok(HashMap::from([
            ("max_speed", s.params.max_speed),
            ("dt", s.params.dt),
            ("max_ticks", s.max_ticks() as f64),
            ("radius", s.params.radius),
            ("sensing_range", s.params.sensing_range),
        ]))
    }
}

impl Batch {
    fn game(&self, i: usize) -> PyResult<&crate::game::Game> {
        if i < self.inner.len() {
            Ok(self.inner.game_at(i))
        } else {
            Err(PyIndexError::new_err(format!(
                "game {i} of a batch of {}",
                self.inner.len()
            )))
        }
    }
}

/// The TOML text of scenario `spec` ("paper", a path, or TOML) with the pursuers' and the
/// evader's strategies set when given (their names in scenario files: `paper`, `voronoi`, …).
#[pyfunction]
#[pyo3(signature = (spec, pursuers=None, evader=None))]
fn scenario_toml(spec: &str, pursuers: Option<&str>, evader: Option<&str>) -> PyResult<String> {
    let mut scenario = load_scenario(spec).map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some(name) = pursuers {
        scenario.set_pursuer_strategy(name.parse().map_err(PyValueError::new_err)?);
    }
    if let Some(name) = evader {
        scenario.set_evader_strategy(name.parse().map_err(PyValueError::new_err)?);
    }
    Ok(scenario.to_toml())
}

/// The module: `Batch`, `scenario_toml`, and the tables the Python side builds its spaces from.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Batch>()?;
    m.add_function(wrap_pyfunction!(scenario_toml, m)?)?;
    m.add("OBS_FIELDS", layout::FIELDS.to_vec())?;
    m.add("OBS_LEN", layout::LEN)?;
    m.add("REWARD_TERMS", Weights::NAMES.to_vec())?;
    m.add("PROTOCOL_VERSION", PROTOCOL_VERSION)?;
    m.add(
        "OUTCOMES",
        ["running", "captured", "escaped", "timeout"].to_vec(),
    )?;
    Ok(())
}
