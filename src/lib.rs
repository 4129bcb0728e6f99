//! castaway: a benchmark harness for the planners that guide a UAV swarm
//! tracking castaways adrift at sea.
//!
//! The system is the one of Anastasiou et al., "Multiple Target Tracking Using
//! a UAV Swarm in Maritime Environments": drones with down-looking cameras track
//! drifting castaways with one Kalman filter per target, fuse estimates by
//! covariance intersection, cluster the targets and plan with a receding-horizon
//! MPC. The harness feeds one problem definition ([`problem`]) to
//! interchangeable backends ([`planners`]) and scores every plan with one
//! evaluator. The equations and defaults are fixed by `MODEL.md` (see the
//! README), section numbers of which the module docs cite.

#![forbid(unsafe_code)]

pub mod budget_study;
pub mod cells;
pub mod cli;
pub mod clock;
pub mod cluster;
pub mod diff;
pub mod environment;
pub mod error;
pub mod estimate;
pub mod experiment;
pub mod files;
pub mod fingerprint;
pub mod gospa;
pub mod instances;
pub mod metrics;
pub mod model;
pub mod mot;
pub mod output;
pub mod planners;
pub mod problem;
pub mod progress;
pub mod report;
pub mod rng;
pub mod scenario;
pub mod sim;
pub mod solve;
pub mod verdict;
