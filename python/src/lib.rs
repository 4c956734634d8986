//! `ldem._ldem`: the extension module of the Python package `ldem`. Cases (parse, set, get,
//! TOML), their derived figures, and runs, on the `ldem` libraries. The pure-Python package
//! `ldem` wraps the raw results in numpy arrays.

use ldem_case::{Case, Error, load_case, prepare, resolve_seed};
use ldem_io::RunDir;
use ldem_run::{BarEvents, Observer, RunInfo, RunOptions, RunResult, Step};
use pyo3::exceptions::{PyKeyError, PyKeyboardInterrupt, PyOSError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// An exception of `ldem._errors` built from a message (and, for a case error, its key).
fn ldem_exception(py: Python<'_>, class: &str, message: String, key: Option<&str>) -> PyErr {
    let made = py
        .import("ldem._errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1((message, key)));
    match made {
        Ok(v) => PyErr::from_value(v),
        Err(e) => e,
    }
}

/// The Python exception of a library error: `CaseError` (a `ValueError`) for an invalid case
/// or argument, `OSError` for a file, `NumericalError` (a `RuntimeError`), `KeyboardInterrupt`.
fn py_err(py: Python<'_>, e: Error) -> PyErr {
    match &e {
        Error::Case(_) | Error::Usage(_) => ldem_exception(py, "CaseError", e.to_string(), e.key()),
        Error::Io { .. } => PyOSError::new_err(e.to_string()),
        Error::Numerical(_) => ldem_exception(py, "NumericalError", e.to_string(), None),
        Error::Interrupted { .. } => PyKeyboardInterrupt::new_err(e.to_string()),
    }
}

/// A Python value as a TOML value: bool, int, float, str, lists and tuples, dicts with string
/// keys; numpy scalars and arrays through `__index__`, `__float__` and `tolist()`.
fn to_toml(v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err("a table's keys must be str"))?;
            t.insert(k, to_toml(&x)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<toml::Value> = v
            .try_iter()?
            .map(|x| x.and_then(|x| to_toml(&x)))
            .collect::<PyResult<_>>()?;
        return Ok(toml::Value::Array(items));
    }
    // numpy: arrays and their scalars.
    if v.hasattr("tolist")? {
        let plain = v.call_method0("tolist")?;
        if !plain.is(v) {
            return to_toml(&plain);
        }
    }
    if v.hasattr("__index__")? {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.hasattr("__float__")? {
        return Ok(toml::Value::Float(v.extract()?));
    }
    Err(PyTypeError::new_err(format!(
        "cannot write a {} as a TOML value (use int, float, bool, str, list or dict)",
        v.get_type().name()?
    )))
}

/// A TOML value as a Python value.
fn from_toml<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(from_toml(py, x)?)?;
            }
            l.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, from_toml(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A JSON value as a Python value (null: None).
fn from_json<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value as J;
    Ok(match v {
        J::Null => py.None().into_bound(py),
        J::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        J::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        J::String(s) => s.into_pyobject(py)?.into_any(),
        J::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(from_json(py, x)?)?;
            }
            l.into_any()
        }
        J::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, from_json(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A case of the lattice discrete element method (see `ldem/_ldem.pyi` for the documentation).
#[pyclass(name = "Case", module = "ldem")]
#[derive(Clone)]
struct PyCase {
    case: Case,
    /// The folder relative voxel paths are read from (the case file's; `None`: the working
    /// directory).
    base: Option<PathBuf>,
}

impl PyCase {
    fn table(&self) -> toml::Table {
        toml::from_str(&self.case.to_toml()).unwrap_or_default()
    }

    /// Reads the case again from a table, as a case file with these values would be read.
    fn reparse(&self, py: Python<'_>, table: &toml::Table, origin: &str) -> PyResult<Case> {
        let text = toml::to_string(table).map_err(|e| PyTypeError::new_err(e.to_string()))?;
        let mut case = Case::parse(&text, origin, &[]).map_err(|e| py_err(py, e))?;
        if case.geometry.voxels.is_some() {
            ldem_case::specimen::resolve_voxels(&mut case, self.base.as_deref())
                .and_then(|_| case.validate())
                .map_err(|e| py_err(py, e))?;
        }
        Ok(case)
    }
}

/// Does this text look like a file name rather than TOML?
fn looks_like_path(s: &str) -> bool {
    !s.contains('\n') && !s.contains('=') && (s.ends_with(".toml") || s.contains('/'))
}

#[pymethods]
impl PyCase {
    /// The default case.
    #[staticmethod]
    fn default(py: Python<'_>) -> PyResult<PyCase> {
        let case = load_case(None, &[]).map_err(|e| py_err(py, e))?;
        Ok(PyCase { case, base: None })
    }

    /// A case from a file (a path, or a string naming an existing file) or from TOML text.
    #[staticmethod]
    fn from_toml(py: Python<'_>, source: &Bound<'_, PyAny>) -> PyResult<PyCase> {
        let path: Option<PathBuf> = if source.is_instance_of::<PyString>() {
            let s: String = source.extract()?;
            let p = PathBuf::from(&s);
            if p.is_file() {
                Some(p)
            } else if looks_like_path(&s) {
                return Err(PyOSError::new_err(format!(
                    "{s}: no such case file (give TOML text or the path of an existing file)"
                )));
            } else {
                None
            }
        } else {
            Some(source.extract::<PathBuf>().map_err(|_| {
                PyTypeError::new_err(
                    "Case.from_toml takes a path (str or os.PathLike) or TOML text",
                )
            })?)
        };
        match path {
            Some(p) => {
                let case = load_case(Some(&p), &[]).map_err(|e| py_err(py, e))?;
                let base = std::fs::canonicalize(&p)
                    .ok()
                    .and_then(|p| p.parent().map(Path::to_path_buf));
                Ok(PyCase { case, base })
            }
            None => {
                let text: String = source.extract()?;
                let mut case = Case::parse(&text, "TOML text", &[]).map_err(|e| py_err(py, e))?;
                if case.geometry.voxels.is_some() {
                    ldem_case::specimen::resolve_voxels(&mut case, None)
                        .and_then(|_| case.validate())
                        .map_err(|e| py_err(py, e))?;
                }
                Ok(PyCase { case, base: None })
            }
        }
    }

    /// Sets a value by its dotted key; `None` removes it (back to its default).
    fn set(&mut self, py: Python<'_>, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(ldem_exception(
                py,
                "CaseError",
                format!("{key}: the key must be dotted names like material.young_modulus"),
                None,
            ));
        }
        let new = if value.is_none() {
            None
        } else {
            Some(to_toml(value)?)
        };
        let shown = new
            .as_ref()
            .map(|v| v.to_string())
            .unwrap_or_else(|| "None".into());
        let mut table = self.table();
        let mut t = &mut table;
        for p in &parts[..parts.len() - 1] {
            let entry = t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            t = match entry {
                toml::Value::Table(t) => t,
                _ => {
                    return Err(ldem_exception(
                        py,
                        "CaseError",
                        format!("{key}: `{p}` is not a table"),
                        None,
                    ));
                }
            };
        }
        let last = parts[parts.len() - 1].to_string();
        match new {
            Some(v) => {
                t.insert(last, v);
            }
            None => {
                t.remove(&last);
            }
        }
        self.case = self.reparse(py, &table, &format!("{key} = {shown}"))?;
        Ok(())
    }

    /// The value of a dotted key; `default` if it is not set (KeyError without a default).
    #[pyo3(signature = (key, default=None))]
    fn get<'py>(
        &self,
        py: Python<'py>,
        key: &str,
        default: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let table = toml::Value::Table(self.table());
        let mut v = &table;
        for p in key.split('.') {
            match v.get(p) {
                Some(x) => v = x,
                None => {
                    return default.ok_or_else(|| {
                        PyKeyError::new_err(format!("{key}: not a key of the case, or not set"))
                    });
                }
            }
        }
        from_toml(py, v)
    }

    /// The case as TOML text with every default filled in.
    fn to_toml(&self) -> String {
        self.case.to_toml()
    }

    /// The whole case as nested dicts.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_toml(py, &toml::Value::Table(self.table()))
    }

    /// A copy.
    fn copy(&self) -> PyCase {
        self.clone()
    }

    fn __copy__(&self) -> PyCase {
        self.clone()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> PyCase {
        self.clone()
    }

    /// The case's name (the default folder of its runs).
    #[getter]
    fn name(&self) -> String {
        self.case.name.clone()
    }

    #[setter]
    fn set_name(&mut self, py: Python<'_>, name: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set(py, "name", name)
    }

    /// Warnings that do not stop a run (as `ldem check` and `ldem run` print them).
    fn warnings(&self) -> Vec<String> {
        self.case.warnings()
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyCase>()
            .map(|o| o.borrow().case.to_toml() == self.case.to_toml())
            .unwrap_or(false)
    }

    fn __repr__(&self) -> String {
        let m = self.case.geometry.modules;
        format!(
            "Case(name={:?}, test={:?}, modules=[{}, {}, {}])",
            self.case.name,
            self.table()
                .get("test")
                .and_then(|t| t.get("kind"))
                .and_then(|k| k.as_str())
                .unwrap_or("tension"),
            m[0],
            m[1],
            m[2]
        )
    }
}

/// The figures that follow from a case, as `ldem check` prints them ([`ldem_run::check`]),
/// with the sizes of the VTK output.
#[pyfunction]
fn check<'py>(py: Python<'py>, case: PyRef<'_, PyCase>) -> PyResult<Bound<'py, PyAny>> {
    let case = &case.case;
    case.check_memory(ldem_io::available_memory())
        .map_err(|e| py_err(py, e))?;
    let k = py
        .detach(|| ldem_run::check(case))
        .map_err(|e| py_err(py, e))?;
    let mut v = serde_json::to_value(&k).map_err(|e| PyTypeError::new_err(e.to_string()))?;
    if let Some(o) = v.as_object_mut() {
        let frame = ldem_io::output::vtu_bytes(k.nodes, k.bars);
        o.insert("final_vtu_bytes".into(), frame.into());
        o.insert("frames".into(), case.output.frames.into());
        let n = if case.output.frames > 0 {
            case.output.frames + 1
        } else {
            0
        };
        o.insert("frames_bytes".into(), (n * frame).into());
    }
    from_json(py, &v)
}

/// What the run's caller sees while it goes: the step, the time, the planned steps.
#[derive(Default)]
struct Progress {
    step: AtomicU64,
    time: AtomicU64,
    planned: AtomicU64,
}

/// The observer of a run from Python: the progress figures, and the run directory if any.
struct Watch<'a> {
    progress: &'a Progress,
    dir: Option<&'a mut RunDir>,
}

impl Observer for Watch<'_> {
    fn started(&mut self, info: &RunInfo) {
        self.progress
            .planned
            .store(info.planned_steps.unwrap_or(0), Ordering::Relaxed);
        if let Some(d) = &mut self.dir {
            d.started(info);
        }
    }
    fn step(&mut self, s: &Step<'_>) -> bool {
        self.progress.step.store(s.steps, Ordering::Relaxed);
        self.progress
            .time
            .store(s.time.to_bits(), Ordering::Relaxed);
        match &mut self.dir {
            Some(d) => d.step(s),
            None => true,
        }
    }
    fn wants_state(&mut self, steps: u64, stopping: bool) -> bool {
        self.dir
            .as_mut()
            .is_some_and(|d| d.wants_state(steps, stopping))
    }
    fn sample(&mut self, row: &ldem_core::experiment::Sample) {
        if let Some(d) = &mut self.dir {
            d.sample(row);
        }
    }
    fn decimate(&mut self, every: u64) {
        if let Some(d) = &mut self.dir {
            d.decimate(every);
        }
    }
    fn bar_events(&mut self, events: &BarEvents<'_>) {
        if let Some(d) = &mut self.dir {
            d.bar_events(events);
        }
    }
    fn wants_bar_events(&self) -> bool {
        self.dir.as_ref().is_some_and(|d| d.wants_bar_events())
    }
}

fn f64_bytes<'py>(py: Python<'py>, v: impl IntoIterator<Item = f64>) -> Bound<'py, PyBytes> {
    let b: Vec<u8> = v.into_iter().flat_map(f64::to_ne_bytes).collect();
    PyBytes::new(py, &b)
}

fn i64_bytes<'py>(py: Python<'py>, v: impl IntoIterator<Item = i64>) -> Bound<'py, PyBytes> {
    let b: Vec<u8> = v.into_iter().flat_map(i64::to_ne_bytes).collect();
    PyBytes::new(py, &b)
}

/// The raw result for `ldem.Run`: `history` as (name, dtype, bytes) in the order of
/// `history.csv`, `summary` as `summary.json` holds it, `final` as (name, dtype, shape,
/// bytes).
fn result_dict<'py>(
    py: Python<'py>,
    r: &RunResult,
    out: Option<&Path>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let history = PyList::empty(py);
    let rows = &r.rows;
    let f = |name: &str, g: &dyn Fn(&ldem_core::experiment::Sample) -> f64| {
        (name.to_string(), "f8", f64_bytes(py, rows.iter().map(g)))
    };
    let i = |name: &str, g: &dyn Fn(&ldem_core::experiment::Sample) -> i64| {
        (name.to_string(), "i8", i64_bytes(py, rows.iter().map(g)))
    };
    let cols = [
        f("time", &|s| s.time),
        f("strain", &|s| s.strain),
        f("stress", &|s| s.stress),
        f("energy_kinetic", &|s| s.energies.kinetic),
        f("energy_elastic", &|s| s.energies.elastic),
        f("energy_fracture", &|s| s.energies.fracture),
        f("energy_damping", &|s| s.energies.damping),
        f("work_external", &|s| s.energies.work),
        f("energy_residual", &|s| s.energies.residual()),
        i("damaged_bars", &|s| s.bars.damaged as i64),
        i("broken_bars", &|s| s.bars.broken as i64),
        i("step", &|s| s.step as i64),
    ];
    debug_assert!(
        cols.iter()
            .zip(ldem_io::output::HISTORY_COLUMNS)
            .all(|(c, n)| c.0 == n)
    );
    for c in cols {
        history.append(c)?;
    }
    for (k, name) in r.extra_columns.iter().enumerate() {
        history.append((
            name,
            "f8",
            f64_bytes(
                py,
                rows.iter()
                    .map(|s| s.extra.get(k).copied().unwrap_or(f64::NAN)),
            ),
        ))?;
    }
    d.set_item("history", history)?;
    let summary = serde_json::to_value(r.summary()).unwrap_or_default();
    d.set_item("summary", from_json(py, &summary)?)?;
    d.set_item("stop_reason", r.stop_reason.name())?;
    d.set_item("failure", r.failure.as_deref())?;
    d.set_item("out", out.map(|p| p.display().to_string()))?;
    let Some(s) = &r.solver else {
        // A run in one process (the only kind this package starts) keeps its final state.
        return Ok(d);
    };
    let m = s.model();
    let (nn, nb) = (m.node_count(), m.bar_count());
    let x = s.previous_positions();
    let (strain, force) = ldem_io::output::final_bars(s);
    let fin = PyList::empty(py);
    let vec3 = |v: &[[f64; 3]]| f64_bytes(py, v.iter().flatten().copied());
    fin.append(("positions", "f8", (nn, 3), vec3(x)))?;
    fin.append(("reference_positions", "f8", (nn, 3), vec3(&m.positions)))?;
    fin.append((
        "displacements",
        "f8",
        (nn, 3),
        f64_bytes(
            py,
            x.iter()
                .zip(&m.positions)
                .flat_map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]]),
        ),
    ))?;
    fin.append(("velocities", "f8", (nn, 3), vec3(s.velocities())))?;
    fin.append((
        "bar_ends",
        "i8",
        (nb, 2),
        i64_bytes(
            py,
            m.ends
                .iter()
                .flat_map(|e| [i64::from(e[0]), i64::from(e[1])]),
        ),
    ))?;
    fin.append((
        "bar_family",
        "i8",
        (nb,),
        i64_bytes(py, (0..nb).map(|b| m.family(b) as i64)),
    ))?;
    fin.append(("bar_damage", "f8", (nb,), f64_bytes(py, s.damage())))?;
    fin.append(("bar_strain", "f8", (nb,), f64_bytes(py, strain)))?;
    fin.append(("bar_force", "f8", (nb,), f64_bytes(py, force)))?;
    let broken: Vec<u8> = s.broken().iter().map(|&b| u8::from(b)).collect();
    fin.append(("broken", "?", (nb,), PyBytes::new(py, &broken)))?;
    d.set_item("final", fin)?;
    Ok(d)
}

/// Writes a progress line to Python's `sys.stderr`. A signal that arrives during the write
/// runs its handler there (an interrupted write checks Python's signals): its exception
/// (`KeyboardInterrupt`, any that is not an `Exception`) is returned, so that it is not lost;
/// an error of the stream itself is not.
fn print_progress(py: Python<'_>, p: &Progress, start: Instant) -> PyResult<()> {
    let step = p.step.load(Ordering::Relaxed);
    let time = f64::from_bits(p.time.load(Ordering::Relaxed));
    let planned = p.planned.load(Ordering::Relaxed);
    let el = start.elapsed().as_secs_f64();
    let rate = step as f64 / el.max(1e-9);
    let left = if planned > 0 {
        format!(
            ", about {:.0} s left",
            planned.saturating_sub(step) as f64 / rate.max(1e-9)
        )
    } else {
        String::new()
    };
    let line = format!("ldem: step {step} t = {time:.4e} s, {rate:.0} steps/s{left}\n");
    let signal = |r: PyResult<Bound<'_, PyAny>>| match r {
        Err(e) if !e.is_instance_of::<pyo3::exceptions::PyException>(py) => Err(e),
        _ => Ok(()),
    };
    if let Ok(e) = py.import("sys").and_then(|s| s.getattr("stderr")) {
        signal(e.call_method1("write", (line,)))?;
        signal(e.call_method0("flush"))?;
    }
    Ok(())
}

/// Runs a case (see `ldem/_ldem.pyi`): the solver on its own threads with the GIL released,
/// the calling thread polling Python's signals every 50 ms; a pending signal (Ctrl-C) stops
/// the run at its next step and its exception is raised once the run has stopped.
#[pyfunction]
#[pyo3(signature = (case, threads=None, out=None, progress=false, force=false))]
fn run<'py>(
    py: Python<'py>,
    case: PyRef<'_, PyCase>,
    threads: Option<usize>,
    out: Option<PathBuf>,
    progress: bool,
    force: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let mut case = case.case.clone();
    resolve_seed(&mut case);
    case.check_memory(ldem_io::available_memory())
        .map_err(|e| py_err(py, e))?;
    let mut dir = match &out {
        Some(o) => Some(RunDir::create(o, &case, force).map_err(|e| py_err(py, e))?),
        None => None,
    };
    // On a pool of the run's threads, dropped after: no thread outlives the call.
    let pool_threads = threads.unwrap_or(case.run.threads as usize);
    let prepared = py
        .detach(|| ldem_run::thread_pool(pool_threads).and_then(|p| p.install(|| prepare(&case))));
    let prepared = match prepared {
        Ok(p) => p,
        Err(e) => {
            if let Some(d) = &dir {
                d.write_error(&e);
            }
            return Err(py_err(py, e));
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    let options = RunOptions {
        threads,
        stop: Some(stop.clone()),
    };
    let figures = Progress::default();
    let start = Instant::now();
    let mut last_print = Instant::now();
    let (result, pending) = polling(
        py,
        &stop,
        || {
            let mut watch = Watch {
                progress: &figures,
                dir: dir.as_mut(),
            };
            ldem_run::run_prepared(&case, prepared, &options, None, &mut watch)
        },
        |py| {
            if progress && last_print.elapsed() >= Duration::from_secs(2) {
                last_print = Instant::now();
                print_progress(py, &figures, start)?;
            }
            Ok(())
        },
    );
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            if let Some(d) = &dir {
                d.write_error(&e);
            }
            return Err(pending.unwrap_or_else(|| py_err(py, e)));
        }
    };
    if progress {
        let line = format!(
            "ldem: {} after {} steps (t = {:.4e} s) in {:.1} s\n",
            result.stop_reason.describe(),
            result.responses.steps,
            result.time_end,
            result.wall_seconds
        );
        if let Ok(e) = py.import("sys").and_then(|s| s.getattr("stderr")) {
            e.call_method1("write", (line,))?;
        }
    }
    if let Some(d) = &mut dir {
        let by = match &pending {
            Some(e) => format!("{} in Python", e.get_type(py).name()?),
            None => "stopped".to_string(),
        };
        d.conclude(&result, || by).map_err(|e| py_err(py, e))?;
    }
    if let Some(e) = pending {
        return Err(e);
    }
    result_dict(py, &result, dir.as_ref().map(|d| d.dir()))
}

fn groups_json(gs: &[ldem_run::scale::Group]) -> serde_json::Value {
    gs.iter()
        .map(|g| serde_json::json!({"name": g.name, "value": g.value, "expression": g.expression}))
        .collect()
}

/// The dimensionless groups of a case ([`ldem_run::scale::groups`]).
#[pyfunction]
fn scale_groups<'py>(py: Python<'py>, case: PyRef<'_, PyCase>) -> PyResult<Bound<'py, PyAny>> {
    let g = ldem_run::scale::groups(&case.case).map_err(|e| py_err(py, e))?;
    let v = serde_json::json!({
        "pi": groups_json(&g.pi),
        "paper": groups_json(&g.paper),
        "characteristic": groups_json(&g.characteristic),
        "module_over_length": g.module_over_length,
        "eps_p": g.eps_p,
    });
    from_json(py, &v)
}

/// Two cases compared by their groups and settings ([`ldem_run::scale::compare`]).
#[pyfunction]
#[pyo3(signature = (a, b, tolerance=ldem_scale::DEFAULT_TOLERANCE))]
fn scale_compare<'py>(
    py: Python<'py>,
    a: PyRef<'_, PyCase>,
    b: PyRef<'_, PyCase>,
    tolerance: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let c = ldem_run::scale::compare(&a.case, &b.case, tolerance).map_err(|e| py_err(py, e))?;
    let v = serde_json::json!({
        "similar": c.is_similar(),
        "tolerance": c.groups.tolerance,
        "groups": c.groups.groups.iter().map(|g| serde_json::json!({
            "group": g.group.to_string(),
            "a": g.value_a,
            "b": g.value_b,
            "relative_difference": g.relative_difference,
            "agrees": g.agrees(tolerance),
            "restore": g.restore.as_ref().map(|r| serde_json::json!({
                "variable": r.variable, "current": r.current, "restoring": r.restoring,
            })),
        })).collect::<Vec<_>>(),
        "single_input_fixes": c.groups.single_input_fixes.iter().map(|r| serde_json::json!({
            "variable": r.variable, "current": r.current, "restoring": r.restoring,
        })).collect::<Vec<_>>(),
        "settings": c.settings.iter().map(|(k, x, y)| serde_json::json!({"key": k, "a": x, "b": y})).collect::<Vec<_>>(),
    });
    from_json(py, &v)
}

/// The case exactly similar to `case` ([`ldem_run::scale::make_similar`]).
#[pyfunction]
#[pyo3(signature = (case, length=1.0, time=1.0, mass=1.0))]
fn scale_make_similar(
    py: Python<'_>,
    case: PyRef<'_, PyCase>,
    length: f64,
    time: f64,
    mass: f64,
) -> PyResult<PyCase> {
    let c =
        ldem_run::scale::make_similar(&case.case, length, time, mass).map_err(|e| py_err(py, e))?;
    Ok(PyCase {
        case: c,
        base: case.base.clone(),
    })
}

/// Runs `f` on a scoped thread with the GIL released, polling Python's signals every 50 ms
/// on the calling thread (and calling `tick` there, with the GIL); a pending signal (or the
/// exception of one that `tick` met) sets `stop`, and its exception is returned once `f` has
/// returned.
fn polling<'py, T: Send>(
    py: Python<'py>,
    stop: &AtomicBool,
    f: impl FnOnce() -> T + Send,
    mut tick: impl FnMut(Python<'py>) -> PyResult<()>,
) -> (T, Option<PyErr>) {
    let done = AtomicBool::new(false);
    let mut pending = None;
    let value = std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            let v = f();
            done.store(true, Ordering::Release);
            v
        });
        while !done.load(Ordering::Acquire) {
            py.detach(|| {
                let until = Instant::now() + Duration::from_millis(50);
                while !done.load(Ordering::Acquire) && Instant::now() < until {
                    std::thread::sleep(Duration::from_millis(2));
                }
            });
            if pending.is_none() {
                if let Err(e) = py.check_signals().and_then(|()| tick(py)) {
                    stop.store(true, Ordering::Relaxed);
                    pending = Some(e);
                }
            } else {
                // A later signal's exception stays with this one's.
                let _ = tick(py);
            }
        }
        match worker.join() {
            Ok(v) => v,
            Err(p) => std::panic::resume_unwind(p),
        }
    });
    (value, pending)
}

/// Runs a study with Ctrl-C stopping it; its result as JSON.
fn study<'py, T: Send>(
    py: Python<'py>,
    threads: Option<usize>,
    go: impl FnOnce(&ldem_run::study::StudyOptions) -> Result<T, Error> + Send,
    json: impl FnOnce(&T) -> serde_json::Value,
) -> PyResult<Bound<'py, PyAny>> {
    let stop = Arc::new(AtomicBool::new(false));
    let options = ldem_run::study::StudyOptions {
        threads,
        stop: Some(stop.clone()),
        ..Default::default()
    };
    let (r, pending) = polling(py, &stop, || go(&options), |_| Ok(()));
    if let Some(e) = pending {
        return Err(e);
    }
    let r = r.map_err(|e| py_err(py, e))?;
    from_json(py, &json(&r))
}

fn group_json(g: &ldem_run::study::Group) -> serde_json::Value {
    use ldem_run::study::RESPONSES;
    let r = &g.realizations;
    let values: serde_json::Map<String, serde_json::Value> = RESPONSES
        .iter()
        .map(|&x| (x.key().to_string(), serde_json::json!(g.values(x))))
        .collect();
    let stats: serde_json::Map<String, serde_json::Value> = RESPONSES
        .iter()
        .map(|&x| (x.key().to_string(), serde_json::json!(g.stats(x))))
        .collect();
    serde_json::json!({
        "name": g.name,
        "seeds": r.iter().map(|d| d.seed).collect::<Vec<_>>(),
        "stop_reasons": r.iter().map(|d| d.stop_reason.name()).collect::<Vec<_>>(),
        "values": values,
        "stats": stats,
    })
}

/// A Monte Carlo study ([`ldem_run::study::monte_carlo`]).
#[pyfunction]
#[pyo3(signature = (case, n, threads=None))]
fn study_mc<'py>(
    py: Python<'py>,
    case: PyRef<'_, PyCase>,
    n: usize,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let case = case.case.clone();
    study(
        py,
        threads,
        |o| ldem_run::study::monte_carlo(&case, n, o),
        |m| {
            serde_json::json!({
                "seed": m.seed,
                "n": n,
                "group": group_json(&m.group),
                "mean_curve": m.mean_curve,
            })
        },
    )
}

/// A size-effect study ([`ldem_run::study::size_effect`]).
#[pyfunction]
#[pyo3(signature = (case, sizes, n, round=false, threads=None))]
fn study_size_effect<'py>(
    py: Python<'py>,
    case: PyRef<'_, PyCase>,
    sizes: Vec<f64>,
    n: usize,
    round: bool,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let case = case.case.clone();
    study(
        py,
        threads,
        |o| ldem_run::study::size_effect(&case, &sizes, round, n, o),
        |s| {
            serde_json::json!({
                "seed": s.seed,
                "n": s.n,
                "notes": s.notes,
                "ft": s.ft,
                "bazant": s.bazant,
                "power_laws": power_laws_json(&s.power_laws),
                "sizes": s.sizes.iter().map(|z| serde_json::json!({
                    "d": z.d,
                    "lambda": z.lambda,
                    "modules": z.modules,
                    "section_area": z.section_area,
                    "strength_ratio": z.strength_ratio,
                    "energy_per_area": z.energy_per_area,
                    "group": group_json(&z.group),
                })).collect::<Vec<_>>(),
            })
        },
    )
}

/// The power-law fits of a study, keyed by response.
fn power_laws_json(fits: &[ldem_run::study::PowerFit]) -> serde_json::Value {
    fits.iter()
        .map(|p| (p.key.to_string(), serde_json::json!(p.fit)))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// A rate-effect study ([`ldem_run::study::rate_effect`]).
#[pyfunction]
#[pyo3(signature = (case, rates, n, threads=None))]
fn study_rate_effect<'py>(
    py: Python<'py>,
    case: PyRef<'_, PyCase>,
    rates: Vec<f64>,
    n: usize,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let case = case.case.clone();
    study(
        py,
        threads,
        |o| ldem_run::study::rate_effect(&case, &rates, n, o),
        |s| {
            serde_json::json!({
                "seed": s.seed,
                "n": s.n,
                "power_laws": power_laws_json(&s.power_laws),
                "rates": s.rates.iter().map(|z| serde_json::json!({
                    "rate": z.rate,
                    "theta": z.theta,
                    "dif": z.dif,
                    "group": group_json(&z.group),
                })).collect::<Vec<_>>(),
            })
        },
    )
}

/// The version and the commit, as `ldem --version` prints them.
#[pyfunction]
fn version() -> &'static str {
    ldem_run::VERSION
}

#[pymodule]
fn _ldem(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCase>()?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    m.add_function(wrap_pyfunction!(scale_groups, m)?)?;
    m.add_function(wrap_pyfunction!(study_mc, m)?)?;
    m.add_function(wrap_pyfunction!(study_size_effect, m)?)?;
    m.add_function(wrap_pyfunction!(study_rate_effect, m)?)?;
    m.add_function(wrap_pyfunction!(scale_compare, m)?)?;
    m.add_function(wrap_pyfunction!(scale_make_similar, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("HISTORY_COLUMNS", ldem_io::output::HISTORY_COLUMNS.to_vec())?;
    Ok(())
}
