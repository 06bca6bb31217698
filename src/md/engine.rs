//! The MD state that every driver (shear integrators, FIRE, damped relaxation) works on:
//! the grains, their neighbour list, the force field and the scratch memory of the force
//! loop. Keeping these together means a driver asks for forces with one call and the
//! neighbour-list bookkeeping (rebuild test, wrap) happens in one place.

use crate::md::forces::{self, Dashpot, Detail, ForceField, ForceWorkspace, KernelPath, PairSums};
use crate::md::neighbor::{NeighborError, NeighborList};
use crate::md::system::System;

/// Which velocity the dashpot of a force evaluation sees: the momenta of the system in
/// their frame, with what restores the rest of the relative velocity (`forces::Dashpot`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DashpotVelocity {
    /// Peculiar momenta; the streaming velocity `rate · y` enters through the separation
    /// (SLLOD; `rate = 0` for a box at rest).
    Peculiar { rate: f64 },
    /// Lab-frame momenta; an image one box up in y moves `image_vx` = γ̇L faster in x
    /// (LAMMPS with `remap v`).
    Lab { image_vx: f64 },
    /// No dashpot: elastic forces only (FIRE, quasistatic states, the implicit dashpot).
    Off,
}

#[derive(Debug, Clone)]
pub struct Engine {
    pub sys: System,
    pub nl: NeighborList,
    pub ff: ForceField,
    /// Force on each grain from the last evaluation.
    pub force: Vec<[f64; 3]>,
    /// Image offset at γ = 0 (the tilt the configuration started with).
    pub offset0: f64,
    /// What the next force evaluations compute (`forces::Detail`): full by default; the
    /// step loop asks for lean evaluations between sample steps, FIRE for forces only.
    pub detail: Detail,
    /// Which pair loop the force evaluations may use (`forces::KernelPath`; the same bits
    /// either way).
    pub kernel: KernelPath,
    pub(crate) ws: ForceWorkspace,
}

impl Engine {
    pub fn new(sys: System, ff: ForceField, skin: f64) -> Self {
        let n = sys.n();
        let offset0 = sys.space.offset;
        Self {
            sys,
            nl: NeighborList::new(skin),
            ff,
            force: vec![[0.0; 3]; n],
            offset0,
            detail: Detail::Full,
            kernel: KernelPath::default(),
            ws: ForceWorkspace::default(),
        }
    }

    /// Set the Lees–Edwards offset for strain γ.
    pub fn set_strain(&mut self, gamma: f64) {
        self.sys.space.offset = self.offset0 + gamma * self.sys.space.l;
    }

    /// Rebuild the neighbour list if the rebuild criterion asks for it. Returns whether it
    /// was rebuilt (then `nl.wrapped()` lists the grains moved across the y boundary).
    pub fn refresh_neighbors(&mut self) -> Result<bool, NeighborError> {
        self.refresh_neighbors_given(None)
    }

    /// [`Self::refresh_neighbors`], with the largest squared displacement since the last
    /// build when the caller measured it on the current positions
    /// (`NeighborList::needs_rebuild_given`).
    pub fn refresh_neighbors_given(
        &mut self,
        max_disp2: Option<f64>,
    ) -> Result<bool, NeighborError> {
        let due = match max_disp2 {
            Some(m) => self.nl.needs_rebuild_given(&self.sys, m),
            None => self.nl.needs_rebuild(&self.sys),
        };
        if due {
            self.nl.build(&mut self.sys)?;
            Ok(true)
        } else {
            Ok(false)
        }
    }

    /// Evaluate forces, the dashpot seeing `self.sys.mom` in the frame `dashpot` names
    /// (`forces::Dashpot`).
    pub fn compute_forces(&mut self, dashpot: DashpotVelocity) -> PairSums {
        let (stream_rate, image_vx, eta_scale) = match dashpot {
            DashpotVelocity::Peculiar { rate } => (rate, 0.0, 1.0),
            DashpotVelocity::Lab { image_vx } => (0.0, image_vx, 1.0),
            DashpotVelocity::Off => (0.0, 0.0, 0.0),
        };
        let dash = Dashpot {
            mom: &self.sys.mom,
            stream_rate,
            image_vx,
        };
        forces::compute(
            &self.ff,
            eta_scale,
            self.detail,
            self.kernel,
            &self.sys,
            dash,
            &self.nl,
            &mut self.ws,
            &mut self.force,
        )
    }

    /// Touching pairs of the last force evaluation, which must have been
    /// [`Detail::Full`] (see `ForceWorkspace::last_contacts`).
    pub fn last_contacts(&self) -> Vec<(usize, usize)> {
        self.ws.last_contacts(&self.nl)
    }

    /// Largest net force on any grain, `max_i |F_i|`.
    pub fn max_force(&self) -> f64 {
        self.force
            .iter()
            .map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt())
            .fold(0.0, f64::max)
    }
}
