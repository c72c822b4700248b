//! The Python package of the node library: `import hil`, a controller of the user's in Python.
//! `next` waits with the GIL released, so that the program's other threads run meanwhile;
//! samples come as tuples of floats (`numpy.asarray` takes them as they are).

use std::path::PathBuf;

use hil_node::{ControllerNode, NodeError};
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
    fn sensor_index(&self, name: &str) -> Option<usize> {
        self.info.sensor_index(name)
    }
    fn reference_index(&self, name: &str) -> Option<usize> {
        self.info.reference_index(name)
    }
    fn command_index(&self, name: &str) -> Option<usize> {
        self.info.command_index(name)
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

/// The node, carried across `Python::detach`: it stays on the thread that made it (the class
/// is `unsendable`, and `detach` runs its closure on the calling thread).
struct OnThisThread<'a>(&'a mut ControllerNode);
// SAFETY: the closure `detach` runs executes on the current thread before it returns.
unsafe impl Send for OnThisThread<'_> {}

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
        let next = py.detach(move || {
            let node = node;
            node.0.next()
        });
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
                    "the loop file declares no parameter `{name}` for this controller"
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

#[pymodule]
fn _hil(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LoopError", m.py().get_type::<LoopError>())?;
    m.add_class::<Controller>()?;
    m.add_class::<LoopInfo>()?;
    m.add_class::<Signal>()?;
    m.add_class::<Tick>()?;
    Ok(())
}
