//! What the experiments measure on probe series: arrival estimates, peaks (first and
//! second extrema above a noise threshold, as the paper uses them), scattering sweeps
//! and their power-law fits, figures, the paper's reproduction, and the inverse problem
//! (`locate`): finding a buried impurity from a surface record.

pub mod arrival;
pub mod figures;
pub mod files;
pub mod fit;
pub mod locate;
pub mod peaks;
pub mod production;
pub mod reproduce;
pub mod scatter;
pub mod sweep;
