//! The solver loop: semi-implicit Euler with substeps, forces, colliders and
//! keyframes, handing every frame to a sink.

use crate::assign;
use crate::colliders::Collider;
use crate::forces::{Force, ForceField};
use crate::keyframe::{
    arrival_acceleration, soft_landing_acceleration, Assignment, AttributeKeyframe,
    AttributeTarget, Hold, PositionKeyframe, Scaling, Targets,
};
use crate::particles::Particles;
use crate::rng::{self, Purpose};
use crate::sink::{Frame, FrameSink, SinkError};
use glam::{Vec3, Vec4};
use rayon::prelude::*;

/// Time discretisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Frames per second (> 0).
    pub fps: f32,
    /// Integration steps per frame (≥ 1).
    pub substeps: u32,
    /// Number of frames written; frame 1 is t = 0.
    pub frames: u32,
}

impl Timing {
    /// The integration step `dt = 1 / (fps · substeps)`, seconds.
    pub fn dt(&self) -> f32 {
        1.0 / (self.fps * self.substeps as f32)
    }

    /// The step nearest to time `t`.
    pub fn step_at(&self, t: f32) -> u64 {
        (t as f64 * self.fps as f64 * self.substeps as f64)
            .round()
            .max(0.0) as u64
    }

    /// Total steps from the first frame to the last.
    pub fn total_steps(&self) -> u64 {
        self.frames.saturating_sub(1) as u64 * self.substeps as u64
    }
}

/// Everything a simulation needs, already validated at the scene level.
#[derive(Debug, Clone)]
pub struct SimSpec {
    /// Seed of every random draw.
    pub seed: u64,
    /// Time discretisation.
    pub timing: Timing,
    /// Initial particle state.
    pub particles: Particles,
    /// Group names, indexed by `Particles::group`.
    pub groups: Vec<String>,
    /// Forces, all acting on every particle.
    pub forces: Vec<Force>,
    /// Colliders, resolved in order after every step.
    pub colliders: Vec<Collider>,
    /// Position keyframes.
    pub position_keyframes: Vec<PositionKeyframe>,
    /// Colour, alpha and radius keyframes.
    pub attribute_keyframes: Vec<AttributeKeyframe>,
}

/// Why a simulation cannot run or stopped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// fps, substeps or frames out of range.
    #[error("invalid timing: {0}")]
    Timing(String),
    /// A keyframe that cannot be honoured.
    #[error("{label}: {message}")]
    Keyframe {
        /// Which keyframe (its label).
        label: String,
        /// What is wrong.
        message: String,
    },
    /// A frame sink failed.
    #[error("writing frame {frame}: {source}")]
    Sink {
        /// Frame number being written.
        frame: u32,
        /// The sink's error.
        source: SinkError,
    },
}

const NONE: u32 = u32::MAX;

/// A position keyframe translated to steps, with its targets resolved.
#[derive(Debug)]
struct PositionKey {
    members: Vec<u32>,
    /// Per member target; filled at `start_step` for deferred assignment.
    targets: Vec<Vec3>,
    pending: Option<(Vec<Vec3>, Option<Vec<Vec4>>, Assignment)>,
    /// Per member destination colour and the colour it started from.
    colors: Option<(Vec<Vec4>, Vec<Vec4>)>,
    /// Per member `r_i`.
    r: Vec<f32>,
    start_step: u64,
    end_step: u64,
    hold_end_step: u64,
    hold_mode: Hold,
    scaling: Scaling,
    arrival_velocity: Option<Vec3>,
    priority: i32,
    index: u32,
}

#[derive(Debug)]
struct AttributeKey {
    members: Vec<u32>,
    target: AttributeTarget,
    start: f32,
    end: f32,
    scaling: Scaling,
    /// Per member start of its own window (start + delay).
    member_start: Vec<f32>,
    /// Per member value captured when the keyframe began (RGBA or radius in x).
    from: Vec<Vec4>,
    captured: bool,
}

/// Per particle control for the current stretch of steps.
#[derive(Clone, Copy)]
struct Control {
    key: u32,
    member: u32,
}

/// A running simulation.
pub struct Simulation {
    seed: u64,
    timing: Timing,
    dt: f32,
    particles: Particles,
    groups: Vec<String>,
    field: ForceField,
    colliders: Vec<Collider>,
    keys: Vec<PositionKey>,
    attrs: Vec<AttributeKey>,
    control: Vec<Control>,
    /// Steps at which the control table must be rebuilt, ascending.
    events: Vec<u64>,
    step: u64,
    frame: u32,
}

/// Particles processed together by one task: long enough to amortise
/// scheduling, short enough to stay in cache through all substeps.
const CHUNK: usize = 2048;

impl Simulation {
    /// Check the spec and prepare the run.
    pub fn new(spec: SimSpec) -> Result<Self, SimError> {
        let t = spec.timing;
        if !(t.fps.is_finite() && t.fps > 0.0) {
            return Err(SimError::Timing(format!(
                "fps must be positive, got {}",
                t.fps
            )));
        }
        if t.substeps == 0 || t.frames == 0 {
            return Err(SimError::Timing(
                "substeps and frames must be at least 1".into(),
            ));
        }
        let dt = t.dt();
        let n = spec.particles.len();
        let mut keys = Vec::with_capacity(spec.position_keyframes.len());
        let mut events = vec![0u64];
        for (index, kf) in spec.position_keyframes.into_iter().enumerate() {
            let bad = |message: String| SimError::Keyframe {
                label: kf.label.clone(),
                message,
            };
            if !(kf.start.is_finite() && kf.end.is_finite() && kf.hold.is_finite())
                || kf.start < 0.0
                || kf.hold < 0.0
            {
                return Err(bad(
                    "start, end and hold must be finite and not negative".into()
                ));
            }
            let start_step = t.step_at(kf.start);
            let end_step = t.step_at(kf.end);
            if end_step <= start_step {
                return Err(bad(format!(
                    "end ({} s) must be at least one step ({:.4} s) after start ({} s)",
                    kf.end, dt, kf.start
                )));
            }
            if let Some(&m) = kf.members.iter().find(|&&m| m as usize >= n) {
                return Err(bad(format!("member {m} out of range ({n} particles)")));
            }
            let hold_end_step = end_step + t.step_at(kf.hold);
            let (targets, pending) = match kf.targets {
                Targets::Initial => (
                    kf.members
                        .iter()
                        .map(|&m| spec.particles.initial_position[m as usize])
                        .collect(),
                    None,
                ),
                Targets::Points {
                    points,
                    colors,
                    assignment,
                } => {
                    if points.is_empty() && !kf.members.is_empty() {
                        return Err(bad("no target points".into()));
                    }
                    if colors.as_ref().is_some_and(|c| c.len() != points.len()) {
                        return Err(bad("target colours and points differ in number".into()));
                    }
                    if let Some(p) = points.iter().find(|p| !p.is_finite()) {
                        return Err(bad(format!("target point {p} is not finite")));
                    }
                    (Vec::new(), Some((points, colors, assignment)))
                }
            };
            let r = kf
                .members
                .iter()
                .map(|&m| {
                    let u = rng::Stream::new(
                        spec.seed,
                        spec.particles.id[m as usize] as u64,
                        0,
                        rng::key(Purpose::Randomness, index as u32),
                    )
                    .uniform();
                    1.0 - kf.randomness.clamp(0.0, 1.0) * u
                })
                .collect();
            events.extend([start_step, end_step, hold_end_step]);
            keys.push(PositionKey {
                members: kf.members,
                targets,
                pending,
                colors: None,
                r,
                start_step,
                end_step,
                hold_end_step,
                hold_mode: kf.hold_mode,
                scaling: kf.scaling,
                arrival_velocity: kf.arrival_velocity,
                priority: kf.priority,
                index: index as u32,
            });
        }
        events.sort_unstable();
        events.dedup();

        let mut attrs = Vec::with_capacity(spec.attribute_keyframes.len());
        for (index, kf) in spec.attribute_keyframes.into_iter().enumerate() {
            let bad = |message: String| SimError::Keyframe {
                label: kf.label.clone(),
                message,
            };
            if !(kf.start.is_finite() && kf.end.is_finite()) || kf.start < 0.0 || kf.end <= kf.start
            {
                return Err(bad(format!(
                    "end ({} s) must be after start ({} s)",
                    kf.end, kf.start
                )));
            }
            if let AttributeTarget::RgbaPerMember(v) = &kf.target {
                if v.len() != kf.members.len() {
                    return Err(bad(format!(
                        "{} colours for {} particles",
                        v.len(),
                        kf.members.len()
                    )));
                }
            }
            if let Some(&m) = kf.members.iter().find(|&&m| m as usize >= n) {
                return Err(bad(format!("member {m} out of range ({n} particles)")));
            }
            let span = kf.end - kf.start;
            let member_start = kf
                .members
                .iter()
                .map(|&m| {
                    let u = rng::Stream::new(
                        spec.seed,
                        spec.particles.id[m as usize] as u64,
                        0,
                        rng::key(Purpose::AttributeDelay, index as u32),
                    )
                    .uniform();
                    kf.start + kf.randomness.clamp(0.0, 1.0) * u * span
                })
                .collect();
            attrs.push(AttributeKey {
                from: Vec::new(),
                captured: false,
                member_start,
                members: kf.members,
                target: kf.target,
                start: kf.start,
                end: kf.end,
                scaling: kf.scaling,
            });
        }

        let mut sim = Simulation {
            seed: spec.seed,
            timing: t,
            dt,
            control: vec![
                Control {
                    key: NONE,
                    member: 0
                };
                n
            ],
            particles: spec.particles,
            groups: spec.groups,
            field: ForceField::new(&spec.forces),
            colliders: spec.colliders,
            keys,
            attrs,
            events,
            step: 0,
            frame: 0,
        };
        sim.rebuild_control();
        Ok(sim)
    }

    /// The current particle state.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// Group names.
    pub fn groups(&self) -> &[String] {
        &self.groups
    }

    /// Time discretisation.
    pub fn timing(&self) -> Timing {
        self.timing
    }

    /// Steps done so far.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The current state as a frame numbered `number`.
    fn frame_view(&self, number: u32) -> Frame<'_> {
        let p = &self.particles;
        Frame {
            number,
            time: self.step as f32 * self.dt,
            position: &p.position,
            velocity: &p.velocity,
            color: &p.color,
            radius: &p.radius,
            id: &p.id,
            age: &p.age,
        }
    }

    /// Run every frame into `sink`, calling `progress(frame, frames)` after
    /// each frame is written, then `sink.finish()`.
    pub fn run(
        &mut self,
        sink: &mut dyn FrameSink,
        progress: &mut dyn FnMut(u32, u32),
    ) -> Result<(), SimError> {
        let frames = self.timing.frames;
        while self.frame < frames {
            if self.frame > 0 {
                self.advance_frame();
            }
            self.frame += 1;
            self.apply_attributes();
            let number = self.frame;
            sink.write_frame(&self.frame_view(number))
                .map_err(|source| SimError::Sink {
                    frame: number,
                    source,
                })?;
            progress(number, frames);
        }
        sink.finish().map_err(|source| SimError::Sink {
            frame: frames,
            source,
        })
    }

    /// Advance one frame (`substeps` steps), rebuilding keyframe control at
    /// every keyframe boundary inside it.
    pub fn advance_frame(&mut self) {
        let frame_end = self.step + self.timing.substeps as u64;
        while self.step < frame_end {
            let next_event = self
                .events
                .iter()
                .copied()
                .find(|&e| e > self.step)
                .unwrap_or(u64::MAX);
            let stop = next_event.min(frame_end);
            self.integrate(self.step, stop);
            self.step = stop;
            if self.events.binary_search(&self.step).is_ok() {
                self.rebuild_control();
            }
        }
    }

    /// Resolve deferred targets of keyframes starting now and recompute, for
    /// every particle, which keyframe (if any) controls it.
    fn rebuild_control(&mut self) {
        let step = self.step;
        for key in &mut self.keys {
            if key.start_step == step {
                if let Some((points, colors, assignment)) = key.pending.take() {
                    let chosen = resolve_targets(
                        self.seed,
                        key.index,
                        &key.members,
                        &points,
                        assignment,
                        &self.particles.position,
                    );
                    key.targets = chosen.iter().map(|&j| points[j as usize]).collect();
                    key.colors = colors.map(|c| {
                        let to = chosen.iter().map(|&j| c[j as usize]).collect();
                        let from = key
                            .members
                            .iter()
                            .map(|&i| self.particles.color[i as usize])
                            .collect();
                        (to, from)
                    });
                }
            }
        }
        self.control.fill(Control {
            key: NONE,
            member: 0,
        });
        let mut best: Vec<(i32, u64, u32)> = vec![(i32::MIN, 0, 0); 0];
        best.resize(self.particles.len(), (i32::MIN, 0, 0));
        for (k, key) in self.keys.iter().enumerate() {
            if !(key.start_step <= step && step < key.hold_end_step.max(key.end_step)) {
                continue;
            }
            let rank = (key.priority, key.start_step, key.index);
            for (m, &i) in key.members.iter().enumerate() {
                let c = &mut self.control[i as usize];
                if c.key == NONE || rank > best[i as usize] {
                    best[i as usize] = rank;
                    *c = Control {
                        key: k as u32,
                        member: m as u32,
                    };
                }
            }
        }
    }

    /// Integrate steps `[from, to)` during which the control table is constant.
    fn integrate(&mut self, from: u64, to: u64) {
        let dt = self.dt;
        let field = &self.field;
        let colliders = &self.colliders;
        let keys = &self.keys;
        let p = &mut self.particles;
        p.position
            .par_chunks_mut(CHUNK)
            .zip(p.velocity.par_chunks_mut(CHUNK))
            .zip(p.age.par_chunks_mut(CHUNK))
            .zip(self.control.par_chunks(CHUNK))
            .for_each(|(((pos, vel), age), ctl)| {
                for step in from..to {
                    let t = step as f32 * dt;
                    for j in 0..pos.len() {
                        step_particle(
                            &mut pos[j],
                            &mut vel[j],
                            ctl[j],
                            step,
                            t,
                            dt,
                            field,
                            colliders,
                            keys,
                        );
                    }
                }
                let elapsed = (to - from) as f32 * dt;
                age.iter_mut().for_each(|a| *a += elapsed);
            });
    }

    /// Set colours, alpha and radius for the current frame time.
    fn apply_attributes(&mut self) {
        let t = self.step as f32 * self.dt;
        let p = &mut self.particles;
        for key in &self.keys {
            let Some((to, from)) = &key.colors else {
                continue;
            };
            if self.step < key.start_step {
                continue;
            }
            let x = (self.step - key.start_step) as f32 / (key.end_step - key.start_step) as f32;
            let w = key.scaling.ease(x);
            for (m, &i) in key.members.iter().enumerate() {
                p.color[i as usize] = from[m].lerp(to[m], w);
            }
        }
        for key in &mut self.attrs {
            if t < key.start {
                continue;
            }
            if !key.captured {
                key.from = key
                    .members
                    .iter()
                    .map(|&i| match key.target {
                        AttributeTarget::Radius(_) => Vec4::splat(p.radius[i as usize]),
                        _ => p.color[i as usize],
                    })
                    .collect();
                key.captured = true;
            }
            for (m, &i) in key.members.iter().enumerate() {
                let s = key.member_start[m];
                let x = if key.end > s {
                    (t - s) / (key.end - s)
                } else {
                    1.0
                };
                let w = if t >= key.end {
                    1.0
                } else {
                    key.scaling.ease(x)
                };
                let from = key.from[m];
                let i = i as usize;
                match &key.target {
                    AttributeTarget::Rgb(c) => {
                        let rgb = from.truncate().lerp(*c, w);
                        p.color[i] = rgb.extend(p.color[i].w);
                    }
                    AttributeTarget::Rgba(c) => p.color[i] = from.lerp(*c, w),
                    AttributeTarget::Alpha(a) => p.color[i].w = from.w + (a - from.w) * w,
                    AttributeTarget::Radius(r) => p.radius[i] = from.x + (r - from.x) * w,
                    AttributeTarget::RgbaPerMember(c) => p.color[i] = from.lerp(c[m], w),
                }
            }
        }
    }
}

/// Match destinations to members when a keyframe starts: the index of the
/// destination point each member gets.
fn resolve_targets(
    seed: u64,
    index: u32,
    members: &[u32],
    points: &[Vec3],
    assignment: Assignment,
    positions: &[Vec3],
) -> Vec<u32> {
    let purpose = rng::key(Purpose::Assign, index);
    match assignment {
        Assignment::InOrder if points.len() >= members.len() => (0..members.len() as u32).collect(),
        Assignment::InOrder | Assignment::Random => {
            assign::fit_indices(points.len(), members.len(), seed, purpose)
        }
        Assignment::Nearest => {
            let chosen = assign::fit_indices(points.len(), members.len(), seed, purpose);
            let dest: Vec<Vec3> = chosen.iter().map(|&j| points[j as usize]).collect();
            let src: Vec<Vec3> = members.iter().map(|&i| positions[i as usize]).collect();
            assign::nearest(&src, &dest)
                .iter()
                .map(|&k| chosen[k as usize])
                .collect()
        }
    }
}

/// One semi-implicit Euler step of one particle.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn step_particle(
    p: &mut Vec3,
    v: &mut Vec3,
    ctl: Control,
    step: u64,
    t: f32,
    dt: f32,
    field: &ForceField,
    colliders: &[Collider],
    keys: &[PositionKey],
) {
    let force = field.acceleration(*p, *v, t);
    let a = if ctl.key == NONE {
        force
    } else {
        let key = &keys[ctl.key as usize];
        let m = ctl.member as usize;
        let target = key.targets[m];
        if step < key.end_step {
            let left = key.end_step - step;
            let progress =
                (step + 1 - key.start_step) as f32 / (key.end_step - key.start_step) as f32;
            let s = key.scaling.physics_weight(progress);
            let steer = match key.arrival_velocity {
                Some(va) => soft_landing_acceleration(*p, *v, target, va, left, dt),
                None => arrival_acceleration(*p, *v, target, left, dt),
            };
            if left == 1 {
                // The plan lands on the target to float rounding; snap so
                // arrival is exact, and let arrival win over contact.
                *v += steer * dt;
                debug_assert!(
                    (*p + *v * dt - target).length()
                        <= 1e-4 * (1.0 + p.length() + target.length() + v.length() * dt),
                    "the arrival plan missed: {} vs {target}",
                    *p + *v * dt
                );
                *p = target;
                return;
            }
            key.r[m] * s * force + steer
        } else {
            match key.hold_mode {
                Hold::Pin => {
                    *p = target;
                    *v = Vec3::ZERO;
                    return;
                }
                Hold::Spring { stiffness, damping } => {
                    force + stiffness * (target - *p) - damping * *v
                }
            }
        }
    };
    *v += a * dt;
    *p += *v * dt;
    for c in colliders {
        c.resolve(p, v);
    }
}
