//! EM of a callable model's parameters `p`, with Q, R, m0 and P0: the core augments the state
//! with `p` (no process noise on it) and takes its smoothed mean as the M-step (docs/guides/python.md).
//! `∂f/∂p` and `∂h/∂p` are central differences.

use std::sync::Arc;

use nalgebra::{DMatrix, SMatrix};
use steer_observers::{
    AugmentedSize, EmSettings, EmVariables, EstimationError, EstimationProblem, Sizes, identify,
};

use crate::estimation::{Fit, prior};
use crate::nonlinear::callables::{CallableProblem, Functions, callable_data, callable_model};

/// The most states of a callable model whose parameters EM estimates.
pub(crate) const MAX_STATES_WITH_PARAMETERS: usize = 8;
/// The most parameters EM estimates.
pub(crate) const MAX_PARAMETERS: usize = 3;

/// An EM fit with the parameters.
#[derive(Debug, Clone)]
pub(crate) struct ParameterFit {
    pub fit: Fit,
    pub params: Vec<f64>,
    /// The parameters after each iteration.
    pub history: Vec<Vec<f64>>,
}

/// EM with the parameters, for one pair of sizes.
pub(crate) trait ParameterEngine {
    fn em(
        &self,
        functions: &Arc<Functions>,
        problem: &CallableProblem,
        vars: EmVariables,
        iterations: usize,
        parameter_cov: &DMatrix<f64>,
    ) -> Result<ParameterFit, EstimationError>;
}

struct SizedParameters<const NX: usize, const NP: usize>;

/// The implementation for `nx` states and `np` parameters.
///
/// # Errors
/// A message outside 1 to [`MAX_STATES_WITH_PARAMETERS`] states and 1 to [`MAX_PARAMETERS`]
/// parameters.
pub(crate) fn parameter_engine(nx: usize, np: usize) -> Result<Box<dyn ParameterEngine>, String> {
    macro_rules! sizes {
        ($($n:literal),*) => {
            match (nx, np) {
                $(
                    ($n, 1) => Ok(Box::new(SizedParameters::<$n, 1>)),
                    ($n, 2) => Ok(Box::new(SizedParameters::<$n, 2>)),
                    ($n, 3) => Ok(Box::new(SizedParameters::<$n, 3>)),
                )*
                _ => Err(format!(
                    "{nx} states and {np} parameters: EM estimates 1 to {MAX_PARAMETERS} \
                     parameters of a model of 1 to {MAX_STATES_WITH_PARAMETERS} states (one \
                     compiled implementation per pair of sizes)"
                )),
            }
        };
    }
    sizes!(1, 2, 3, 4, 5, 6, 7, 8)
}

impl<const NX: usize, const NP: usize> ParameterEngine for SizedParameters<NX, NP>
where
    Sizes<NX, NP>: AugmentedSize<NX, NP>,
{
    fn em(
        &self,
        functions: &Arc<Functions>,
        p: &CallableProblem,
        vars: EmVariables,
        iterations: usize,
        parameter_cov: &DMatrix<f64>,
    ) -> Result<ParameterFit, EstimationError> {
        let model = callable_model::<NX, NP>(functions, p)?;
        let (schedule, log) = callable_data(functions, p)?;
        let problem = EstimationProblem::new(&model, prior(&p.m0, &p.p0)?, 0.0, &schedule, &log)?
            .with_parameter_prior(SMatrix::<f64, NP, NP>::from_iterator(
            parameter_cov.iter().copied(),
        ))?;
        let mut settings = EmSettings::pykalman(iterations, vars);
        settings.estimate.parameters = true;
        settings.ekf = crate::estimation::to_last_step(settings.ekf, &schedule);
        // the fit returns no trajectory: EM need not keep one
        settings.keep_trajectory = false;
        let fit = identify(&problem, &settings)?;
        Ok(ParameterFit {
            fit: Fit::from_em(&fit, &p.r, &p.m0, vars),
            params: fit.params.iter().copied().collect(),
            history: fit.history.iter().map(|h| h.params.clone()).collect(),
        })
    }
}
