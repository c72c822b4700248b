//! The Python package of the node library: `import hil`, a program of the user's in Python in
//! a place of the loop — `hil.Controller`, `hil.Reference` or `hil.Plant`. Waits run with the
//! GIL released, so that the program's other threads run meanwhile; samples come as tuples
//! of floats (`numpy.asarray` takes them as they are).

use std::path::PathBuf;

use hil_node::{ControllerNode, ModelError, NodeError, PlantModel, PlantNode, ReferenceNode};
use pyo3::create_exception;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

create_exception!(
    hil,
    LoopError,
    PyRuntimeError,
    "The loop broke, or could not be opened."
);

fn loop_error(e: NodeError) -> PyErr {
    LoopError::new_err(e.to_string())
}

/// One signal of a stream.
#[pyclass(frozen, module = "hil")]
#[derive(Clone)]
struct Signal {
    #[pyo3(get)]
    name: String,
    #[pyo3(get)]
    unit: String,
    #[pyo3(get)]
    index: usize,
}

#[pymethods]
impl Signal {
    fn __repr__(&self) -> String {
        format!("Signal({:?}, {:?}, {})", self.name, self.unit, self.index)
    }
}

fn signals(of: &[hil_node::Signal]) -> Vec<Signal> {
    of.iter()
        .map(|s| Signal {
            name: s.name.clone(),
            unit: s.unit.clone(),
            index: s.index,
        })
        .collect()
}

/// The resolved plan of the loop.
#[pyclass(frozen, module = "hil")]
struct LoopInfo {
    info: hil_node::LoopInfo,
}

#[pymethods]
impl LoopInfo {
    #[getter]
    fn name(&self) -> &str {
        &self.info.name
    }
    #[getter]
    fn realtime(&self) -> bool {
        self.info.realtime
    }
    #[getter]
    fn rate_hz(&self) -> f64 {
        self.info.rate_hz
    }
    #[getter]
    fn dt_s(&self) -> f64 {
        self.info.dt_s
    }
    #[getter]
    fn ticks(&self) -> u64 {
        self.info.ticks
    }
    #[getter]
    fn rig(&self) -> &str {
        &self.info.rig
    }
    #[getter]
    fn sensor(&self) -> Vec<Signal> {
        signals(&self.info.sensor)
    }
    #[getter]
    fn reference(&self) -> Vec<Signal> {
        signals(&self.info.reference)
    }
    #[getter]
    fn command(&self) -> Vec<Signal> {
        signals(&self.info.command)
    }
    #[getter]
    fn parameters(&self) -> Vec<Signal> {
        signals(&self.info.parameters)
    }
    #[getter]
    fn inputs(&self) -> usize {
        self.info.inputs
    }
    /// The rig's numbers by their key in its `[rig]` section (`mass_kg`).
    #[getter]
    fn rig_parameters(&self) -> std::collections::BTreeMap<String, f64> {
        self.info.rig_parameters.iter().cloned().collect()
    }
    fn sensor_index(&self, name: &str) -> Option<usize> {
        self.info.sensor_index(name)
    }
    fn reference_index(&self, name: &str) -> Option<usize> {
        self.info.reference_index(name)
    }
    fn command_index(&self, name: &str) -> Option<usize> {
        self.info.command_index(name)
    }
    fn rig_parameter(&self, path: &str) -> Option<f64> {
        self.info.rig_parameter(path)
    }
    fn __repr__(&self) -> String {
        format!(
            "LoopInfo(name={:?}, rig={:?}, rate_hz={}, ticks={}, realtime={})",
            self.info.name, self.info.rig, self.info.rate_hz, self.info.ticks, self.info.realtime
        )
    }
}

/// Sensor k and reference k.
#[pyclass(frozen, module = "hil")]
struct Tick {
    #[pyo3(get)]
    k: u64,
    #[pyo3(get)]
    time_s: f64,
    #[pyo3(get)]
    sensor: Py<PyTuple>,
    #[pyo3(get)]
    reference: Py<PyTuple>,
}

/// A node, carried across `Python::detach`: it stays on the thread that made it (the classes
/// are `unsendable`, and `detach` runs its closure on the calling thread).
struct OnThisThread<T>(T);
// SAFETY: the closure `detach` runs executes on the current thread before it returns.
unsafe impl<T> Send for OnThisThread<T> {}

/// A process in the controller's place of a loop.
#[pyclass(unsendable, module = "hil")]
struct Controller {
    node: Option<ControllerNode>,
    info: Py<LoopInfo>,
}

impl Controller {
    fn node(&mut self) -> PyResult<&mut ControllerNode> {
        self.node
            .as_mut()
            .ok_or_else(|| LoopError::new_err("the controller is closed"))
    }
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (loop_file = None))]
    fn new(py: Python<'_>, loop_file: Option<PathBuf>) -> PyResult<Controller> {
        let node = match loop_file {
            Some(path) => ControllerNode::open(&path),
            None => ControllerNode::from_env(),
        }
        .map_err(loop_error)?;
        let info = Py::new(
            py,
            LoopInfo {
                info: node.info().clone(),
            },
        )?;
        Ok(Controller {
            node: Some(node),
            info,
        })
    }

    #[getter]
    fn info(&self, py: Python<'_>) -> Py<LoopInfo> {
        self.info.clone_ref(py)
    }

    fn next(&mut self, py: Python<'_>) -> PyResult<Option<Tick>> {
        let node = OnThisThread(self.node()?);
        // The tick holds its samples in place in shared memory, which stay on this thread.
        let next = py
            .detach(move || {
                let node = node;
                OnThisThread(node.0.next())
            })
            .0;
        match next.map_err(loop_error)? {
            Some(tick) => Ok(Some(Tick {
                k: tick.k,
                time_s: tick.time_s,
                sensor: PyTuple::new(py, tick.sensor())?.unbind(),
                reference: PyTuple::new(py, tick.reference())?.unbind(),
            })),
            None => Ok(None),
        }
    }

    fn ticks(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<Tick>> {
        self.next(py)
    }

    /// The value of the declared parameter `name` at the current tick.
    fn parameter(&mut self, name: &str) -> PyResult<f64> {
        let node = self.node()?;
        node.info()
            .parameter_index(name)
            .and_then(|i| node.parameter(i))
            .ok_or_else(|| {
                pyo3::exceptions::PyKeyError::new_err(format!(
                    "the loop file declares no parameter `{name}` for this program"
                ))
            })
    }

    fn send(&mut self, tick: u64, command: Vec<f64>) -> PyResult<()> {
        self.node()?.send(tick, &command).map_err(loop_error)
    }

    fn close(&mut self) -> PyResult<()> {
        match self.node.take() {
            Some(node) => node.finish().map_err(loop_error),
            None => Ok(()),
        }
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    #[pyo3(signature = (*_exception))]
    fn __exit__(&mut self, _exception: &Bound<'_, PyTuple>) -> PyResult<()> {
        self.close()
    }
}

/// The tick whose reference the generator publishes next.
#[pyclass(frozen, module = "hil")]
struct ReferenceTick {
    #[pyo3(get)]
    k: u64,
    #[pyo3(get)]
    time_s: f64,
    /// The latest sensor sample seen, and its tick.
    #[pyo3(get)]
    sensor: Py<PyTuple>,
    #[pyo3(get)]
    sensor_tick: u64,
}

/// A process in the reference generator's place of a loop.
#[pyclass(unsendable, module = "hil")]
struct Reference {
    node: Option<ReferenceNode>,
    info: Py<LoopInfo>,
}

impl Reference {
    fn node(&mut self) -> PyResult<&mut ReferenceNode> {
        self.node
            .as_mut()
            .ok_or_else(|| LoopError::new_err("the reference generator is closed"))
    }
}

#[pymethods]
impl Reference {
    #[new]
    #[pyo3(signature = (loop_file = None))]
    fn new(py: Python<'_>, loop_file: Option<PathBuf>) -> PyResult<Reference> {
        let node = match loop_file {
            Some(path) => ReferenceNode::open(&path),
            None => ReferenceNode::from_env(),
        }
        .map_err(loop_error)?;
        let info = Py::new(
            py,
            LoopInfo {
                info: node.info().clone(),
            },
        )?;
        Ok(Reference {
            node: Some(node),
            info,
        })
    }

    #[getter]
    fn info(&self, py: Python<'_>) -> Py<LoopInfo> {
        self.info.clone_ref(py)
    }

    fn next(&mut self, py: Python<'_>) -> PyResult<Option<ReferenceTick>> {
        let node = OnThisThread(self.node()?);
        let next = py.detach(move || {
            let node = node;
            node.0.next()
        });
        match next.map_err(loop_error)? {
            Some(tick) => Ok(Some(ReferenceTick {
                k: tick.k,
                time_s: tick.time_s,
                sensor: PyTuple::new(py, tick.sensor())?.unbind(),
                sensor_tick: tick.sensor_tick(),
            })),
            None => Ok(None),
        }
    }

    fn ticks(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<ReferenceTick>> {
        self.next(py)
    }

    /// The value of the declared parameter `name` at the tick offered last.
    fn parameter(&mut self, name: &str) -> PyResult<f64> {
        let node = self.node()?;
        node.info()
            .parameter_index(name)
            .and_then(|i| node.parameter(i))
            .ok_or_else(|| {
                pyo3::exceptions::PyKeyError::new_err(format!(
                    "the loop file declares no parameter `{name}` for this program"
                ))
            })
    }

    fn send(&mut self, tick: u64, reference: Vec<f64>) -> PyResult<()> {
        self.node()?.send(tick, &reference).map_err(loop_error)
    }

    fn close(&mut self) -> PyResult<()> {
        match self.node.take() {
            Some(node) => node.finish().map_err(loop_error),
            None => Ok(()),
        }
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    #[pyo3(signature = (*_exception))]
    fn __exit__(&mut self, _exception: &Bound<'_, PyTuple>) -> PyResult<()> {
        self.close()
    }
}

/// A Python object with `measure(tick) -> sequence of floats` and
/// `advance(tick, command, reference)`, as the loop drives it. The GIL is taken for each call
/// and released between them.
struct PythonModel {
    model: Py<PyAny>,
    sensor_len: usize,
}

/// An exception of the model, as the loop's fault names it: its type and words.
fn model_error(py: Python<'_>, e: PyErr) -> ModelError {
    let kind = e
        .get_type(py)
        .name()
        .map_or_else(|_| "exception".to_string(), |n| n.to_string());
    format!("{kind}: {}", e.value(py)).into()
}

impl PlantModel for PythonModel {
    fn measure(&mut self, tick: u64, out: &mut [f64]) -> Result<(), ModelError> {
        Python::attach(|py| {
            let values: Vec<f64> = self
                .model
                .call_method1(py, "measure", (tick,))
                .and_then(|v| v.extract(py))
                .map_err(|e| model_error(py, e))?;
            if values.len() != self.sensor_len {
                return Err(format!(
                    "measure returned {} values; the rig has {} sensor signals",
                    values.len(),
                    self.sensor_len
                )
                .into());
            }
            out.copy_from_slice(&values);
            Ok(())
        })
    }

    fn advance(&mut self, tick: u64, command: &[f64], reference: &[f64]) -> Result<(), ModelError> {
        Python::attach(|py| {
            let command = PyTuple::new(py, command).map_err(|e| model_error(py, e))?;
            let reference = PyTuple::new(py, reference).map_err(|e| model_error(py, e))?;
            self.model
                .call_method1(py, "advance", (tick, command, reference))
                .map_err(|e| model_error(py, e))?;
            Ok(())
        })
    }
}

/// A process in the plant's place of a loop: `run(model)` makes the model the loop's clock
/// master until the loop ends.
#[pyclass(unsendable, module = "hil")]
struct Plant {
    node: Option<PlantNode>,
    info: Py<LoopInfo>,
}

#[pymethods]
impl Plant {
    #[new]
    #[pyo3(signature = (loop_file = None))]
    fn new(py: Python<'_>, loop_file: Option<PathBuf>) -> PyResult<Plant> {
        let node = match loop_file {
            Some(path) => PlantNode::open(&path),
            None => PlantNode::from_env(),
        }
        .map_err(loop_error)?;
        let info = Py::new(
            py,
            LoopInfo {
                info: node.info().clone(),
            },
        )?;
        Ok(Plant {
            node: Some(node),
            info,
        })
    }

    #[getter]
    fn info(&self, py: Python<'_>) -> Py<LoopInfo> {
        self.info.clone_ref(py)
    }

    /// Runs the loop with `model` in the plant's place, to its end; a `LoopError` names what
    /// ended it otherwise (an exception of the model, with its tick).
    fn run(&mut self, py: Python<'_>, model: Py<PyAny>) -> PyResult<()> {
        let node = self
            .node
            .take()
            .ok_or_else(|| LoopError::new_err("this plant has run its loop"))?;
        let mut model = PythonModel {
            sensor_len: node.info().sensor.len(),
            model,
        };
        let run = OnThisThread((node, &mut model));
        py.detach(move || {
            let run = run;
            let (node, model) = run.0;
            node.run(model)
        })
        .map_err(loop_error)
    }
}

#[pymodule]
fn _hil(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LoopError", m.py().get_type::<LoopError>())?;
    m.add_class::<Controller>()?;
    m.add_class::<Reference>()?;
    m.add_class::<ReferenceTick>()?;
    m.add_class::<Plant>()?;
    m.add_class::<LoopInfo>()?;
    m.add_class::<Signal>()?;
    m.add_class::<Tick>()?;
    Ok(())
}
