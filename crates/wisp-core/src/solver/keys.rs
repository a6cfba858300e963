//! Steering keyframes (position, boundary and density) translated to steps:
//! a [`Key`] each, built and checked once by `Simulation::new`, its deferred
//! destinations matched to its members when it starts, and its figures
//! summed up when its steering ends.

use super::density::DensityKey;
use super::{Control, SimError};
use crate::assign;
use crate::colliders::Collider;
use crate::density::DensityKeyframe;
use crate::keyframe::{
    Assignment, Hold, PositionKeyframe, Scaling, Stagger, StaggerBy, Targets, VelocityKeyframe,
};
use crate::morph;
use crate::particles::Particles;
use crate::plausibility::{self, KeyframeStats, PathAcc, PathStats, Plausibility};
use crate::region::Morph;
use crate::rng::{self, Purpose};
use crate::route::{self, Avoid};
use crate::time::{Timing, Window, WindowSteps};
use glam::{Vec3, Vec4};
use rayon::prelude::*;

/// Destinations matched to members only when the keyframe starts: points,
/// their colours, and how they are matched.
pub(super) type Pending = (Vec<Vec3>, Option<Vec<Vec4>>, Assignment);

/// A steering keyframe (position, boundary or density) translated to steps.
#[derive(Debug)]
pub(super) struct Key {
    pub(super) label: String,
    pub(super) members: Vec<u32>,
    /// Per member destination; filled at `start_step` for deferred
    /// assignment and density keyframes, and where each member landed after
    /// a density keyframe's end.
    pub(super) targets: Vec<Vec3>,
    pub(super) pending: Option<Pending>,
    /// Per member destination colour and the colour it started from.
    pub(super) colors: Option<(Vec<Vec4>, Vec<Vec4>)>,
    /// Per member `r_i`.
    pub(super) r: Vec<f32>,
    pub(super) randomness: f32,
    pub(super) start_step: u64,
    pub(super) end_step: u64,
    pub(super) hold_end_step: u64,
    pub(super) hold_mode: Hold,
    pub(super) scaling: Scaling,
    pub(super) arrival_velocity: Option<Vec3>,
    pub(super) priority: i32,
    /// Unique over all keys: position keyframes first, then density ones.
    pub(super) index: u32,
    pub(super) plausibility: Option<Plausibility>,
    pub(super) morph: Option<Morph>,
    /// How tightly a morph's members follow their temporary targets.
    pub(super) confine: f32,
    /// A morph between two shapes in one plane (`MorphField::plane`).
    pub(super) planar: bool,
    /// Staggered arrival, and once started each member's own end step
    /// (empty: every member ends at `end_step`).
    pub(super) stagger: Option<Stagger>,
    pub(super) ends: Vec<u64>,
    /// A velocity keyframe's velocity to arrive at (positions stay free).
    pub(super) velocity: Option<Vec3>,
    /// A morph's temporary-target knots or members' routes around
    /// colliders, `SEGMENTS + 1` per member, knot by knot (see
    /// `start_paths`), made when the key starts (empty before, and for keys
    /// that neither morph nor route).
    pub(super) knots: Vec<Vec3>,
    /// How members avoid colliders (`None`: they don't).
    pub(super) avoid: Option<Avoid>,
    /// Which members follow their route (keys without a morph whose knots
    /// are routes; the others take the ordinary plan). Empty otherwise.
    pub(super) routed: Vec<bool>,
    /// Sum up the members' actual paths (see `Simulation::measure_paths`).
    pub(super) measure: bool,
    pub(super) density: Option<Box<DensityKey>>,
    /// The motion its targets ride with during the hold.
    pub(super) motion: Option<std::sync::Arc<crate::motion::PoseTrack>>,
    /// Its figures so far; the sums cover the members this run owns.
    pub(super) stats: KeyframeStats,
}

/// What every steering keyframe sets besides its label and window,
/// whatever its kind.
struct Steering {
    hold_mode: Hold,
    scaling: Scaling,
    randomness: f32,
    priority: i32,
    plausibility: Option<Plausibility>,
}

/// `x` in [0, 1], or 1 when it is not a number.
fn unit_or_one(x: f32) -> f32 {
    if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// Every steering key of a spec, checked: position keyframes in spec order,
/// then density keyframes, then velocity keyframes (their `index` continues
/// the count). A velocity keyframe may not share a particle and a moment
/// with any other steering keyframe.
pub(super) fn build(
    t: Timing,
    seed: u64,
    particles: &Particles,
    position: Vec<PositionKeyframe>,
    density: Vec<DensityKeyframe>,
    velocity: Vec<VelocityKeyframe>,
) -> Result<Vec<Key>, SimError> {
    let mut keys = Vec::with_capacity(position.len() + density.len() + velocity.len());
    for (index, kf) in position.into_iter().enumerate() {
        keys.push(Key::position(t, seed, particles, index as u32, kf)?);
    }
    let first_density = keys.len();
    for (di, kf) in density.into_iter().enumerate() {
        let index = (first_density + di) as u32;
        keys.push(Key::density(t, particles.len(), index, kf)?);
    }
    let first_velocity = keys.len();
    for (vi, kf) in velocity.into_iter().enumerate() {
        let index = (first_velocity + vi) as u32;
        keys.push(Key::velocity(t, seed, particles, index, kf)?);
    }
    check_velocity_overlaps(
        &keys[..first_velocity],
        &keys[first_velocity..],
        t.dt(),
        particles.len(),
    )?;
    Ok(keys)
}

/// A velocity key steers velocity only: it must not overlap, on a shared
/// particle, a key that steers (or holds) positions.
fn check_velocity_overlaps(
    steering: &[Key],
    velocity: &[Key],
    dt: f32,
    n: usize,
) -> Result<(), SimError> {
    for v in velocity {
        let mut mine = vec![false; n];
        for &i in &v.members {
            mine[i as usize] = true;
        }
        for k in steering {
            let (from, to) = (
                v.start_step.max(k.start_step),
                v.end_step.min(k.hold_end_step),
            );
            if from >= to {
                continue;
            }
            let shared = match &k.density {
                Some(d) => d.candidates.iter().any(|&i| mine[i as usize]),
                None => k.members.iter().any(|&i| mine[i as usize]),
            };
            if shared {
                return Err(SimError::keyframe(
                    &v.label,
                    format!(
                        "overlaps {} on the same particles from {} s to {} s: a velocity keyframe \
                         may only steer particles no position, boundary or density keyframe holds",
                        k.label,
                        from as f32 * dt,
                        to as f32 * dt
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The steps at which the control table must be rebuilt, ascending: the
/// first, and every key's start, end and hold end.
pub(super) fn events(keys: &[Key]) -> Vec<u64> {
    let mut events = vec![0u64];
    for key in keys {
        events.extend([key.start_step, key.end_step, key.hold_end_step]);
    }
    events.sort_unstable();
    events.dedup();
    events
}

/// A steering keyframe's window on the step grid, and its plausibility
/// parameters, checked.
pub(super) fn check_window(
    t: Timing,
    label: &str,
    window: &Window,
    plausibility: Option<&Plausibility>,
) -> Result<WindowSteps, SimError> {
    let steps = window
        .steps(t)
        .map_err(|e| SimError::keyframe(label, e.to_string()))?;
    if let Some(p) = plausibility {
        p.check().map_err(|e| SimError::keyframe(label, e))?;
    }
    Ok(steps)
}

/// A stagger fits its keyframe: a spread shorter than the window (the first
/// arrival comes at least one step after the start), and no morph (whose
/// temporary targets run on the whole window).
fn check_stagger(key: &Key, s: &Stagger, morph: bool, dt: f32) -> Result<(), SimError> {
    let window = (key.end_step - key.start_step) as f32 * dt;
    if !(s.spread.is_finite() && s.spread >= 0.0) {
        return Err(SimError::keyframe(
            &key.label,
            "stagger spread must be a number of seconds ≥ 0",
        ));
    }
    if s.spread >= window {
        return Err(SimError::keyframe(
            &key.label,
            format!(
                "stagger spread {} s does not fit in the window ({window} s)",
                s.spread
            ),
        ));
    }
    if morph {
        return Err(SimError::keyframe(
            &key.label,
            "stagger does not combine with morph_from yet",
        ));
    }
    Ok(())
}

/// Every index in `list` names one of the `n` particles.
pub(super) fn check_members(label: &str, list: &[u32], n: usize) -> Result<(), SimError> {
    match list.iter().find(|&&m| m as usize >= n) {
        Some(m) => Err(SimError::keyframe(
            label,
            format!("member {m} out of range ({n} particles)"),
        )),
        None => Ok(()),
    }
}

/// A position keyframe's destinations: each member's emission point now, or
/// checked points matched to the members when the keyframe starts.
fn position_targets(
    label: &str,
    targets: Targets,
    members: &[u32],
    initial_position: &[Vec3],
) -> Result<(Vec<Vec3>, Option<Pending>), SimError> {
    match targets {
        Targets::Initial => Ok((
            members
                .iter()
                .map(|&m| initial_position[m as usize])
                .collect(),
            None,
        )),
        Targets::Points {
            points,
            colors,
            assignment,
        } => {
            if points.is_empty() && !members.is_empty() {
                return Err(SimError::keyframe(label, "no target points"));
            }
            if colors.as_ref().is_some_and(|c| c.len() != points.len()) {
                return Err(SimError::keyframe(
                    label,
                    "target colours and points differ in number",
                ));
            }
            if let Some(p) = points.iter().find(|p| !p.is_finite()) {
                return Err(SimError::keyframe(
                    label,
                    format!("target point {p} is not finite"),
                ));
            }
            Ok((Vec::new(), Some((points, colors, assignment))))
        }
    }
}

/// `r_i` of each member of steering key `index`: `1 - randomness·u`, `u`
/// keyed by (seed, id, key).
pub(super) fn randomness_draws(
    seed: u64,
    ids: &[u32],
    members: &[u32],
    index: u32,
    randomness: f32,
) -> Vec<f32> {
    weight_draws(
        seed,
        ids,
        members,
        rng::key(Purpose::Randomness, index),
        randomness,
    )
}

/// `1 - randomness·u` for each member, `u` drawn from (seed, id, `purpose`):
/// the physics weights of any keyframe kind (its own purpose key).
pub(super) fn weight_draws(
    seed: u64,
    ids: &[u32],
    members: &[u32],
    purpose: u64,
    randomness: f32,
) -> Vec<f32> {
    members
        .iter()
        .map(|&m| {
            let u = rng::Stream::new(seed, ids[m as usize] as u64, 0, purpose).uniform();
            1.0 - randomness.clamp(0.0, 1.0) * u
        })
        .collect()
}

impl Key {
    /// A key of no members yet, its window checked: the one place keys are
    /// made.
    fn new(
        t: Timing,
        label: String,
        index: u32,
        window: &Window,
        s: Steering,
    ) -> Result<Key, SimError> {
        let steps = check_window(t, &label, window, s.plausibility.as_ref())?;
        Ok(Key {
            stats: KeyframeStats {
                label: label.clone(),
                ..KeyframeStats::default()
            },
            label,
            members: Vec::new(),
            targets: Vec::new(),
            pending: None,
            colors: None,
            r: Vec::new(),
            randomness: s.randomness,
            start_step: steps.start,
            end_step: steps.end,
            hold_end_step: steps.hold_end,
            hold_mode: s.hold_mode,
            scaling: s.scaling,
            arrival_velocity: None,
            priority: s.priority,
            index,
            measure: s.plausibility.is_some(),
            plausibility: s.plausibility,
            morph: None,
            confine: 0.0,
            planar: false,
            stagger: None,
            ends: Vec::new(),
            velocity: None,
            knots: Vec::new(),
            avoid: None,
            routed: Vec::new(),
            density: None,
            motion: None,
        })
    }

    /// The key of position (or boundary) keyframe number `index`, checked.
    fn position(
        t: Timing,
        seed: u64,
        particles: &Particles,
        index: u32,
        kf: PositionKeyframe,
    ) -> Result<Key, SimError> {
        let PositionKeyframe {
            label,
            members,
            targets,
            window,
            hold_mode,
            scaling,
            randomness,
            arrival_velocity,
            priority,
            plausibility,
            morph,
            confine,
            stagger,
            avoid,
            motion,
        } = kf;
        let steering = Steering {
            hold_mode,
            scaling,
            randomness,
            priority,
            plausibility,
        };
        let mut key = Key::new(t, label, index, &window, steering)?;
        check_members(&key.label, &members, particles.len())?;
        if let Some(s) = &stagger {
            check_stagger(&key, s, morph.is_some(), t.dt())?;
        }
        let (targets, pending) =
            position_targets(&key.label, targets, &members, &particles.initial_position)?;
        let r = randomness_draws(seed, &particles.id, &members, index, randomness);
        key.stats.members = members.len() as u64;
        key.measure |= morph.is_some();
        Ok(Key {
            members,
            targets,
            pending,
            r,
            arrival_velocity,
            motion,
            planar: morph.as_ref().is_some_and(|m| m.0.plane().is_some()),
            stagger,
            // A route is followed as tightly as its `follow` says; a morph's
            // knots (routed or not) by its `confine`.
            confine: unit_or_one(match (&morph, &avoid) {
                (None, Some(a)) => a.follow,
                _ => confine,
            }),
            avoid: avoid.filter(|a| a.clearance > 0.0 && a.clearance.is_finite()),
            morph,
            ..key
        })
    }

    /// The key of velocity keyframe `kf`, checked; `index` counts on.
    fn velocity(
        t: Timing,
        seed: u64,
        particles: &Particles,
        index: u32,
        kf: VelocityKeyframe,
    ) -> Result<Key, SimError> {
        let VelocityKeyframe {
            label,
            members,
            to,
            window,
            scaling,
            randomness,
        } = kf;
        let steering = Steering {
            hold_mode: Hold::Pin,
            scaling,
            randomness,
            priority: 0,
            plausibility: None,
        };
        let window = Window {
            hold: 0.0,
            ..window
        };
        let mut key = Key::new(t, label, index, &window, steering)?;
        check_members(&key.label, &members, particles.len())?;
        if !to.is_finite() {
            return Err(SimError::keyframe(
                &key.label,
                format!("velocity {to} is not finite"),
            ));
        }
        let r = randomness_draws(seed, &particles.id, &members, index, randomness);
        key.stats.members = members.len() as u64;
        Ok(Key {
            targets: vec![Vec3::ZERO; members.len()],
            members,
            r,
            velocity: Some(to),
            ..key
        })
    }

    /// The key of a density keyframe, checked; `index` counts on from the
    /// position keyframes. Its members are chosen when it starts.
    fn density(t: Timing, n: usize, index: u32, kf: DensityKeyframe) -> Result<Key, SimError> {
        let DensityKeyframe {
            label,
            candidates,
            source,
            targets,
            refine,
            window,
            hold_mode,
            scaling,
            randomness,
            plausibility,
            priority,
            arrival_velocity,
        } = kf;
        let steering = Steering {
            hold_mode,
            scaling,
            randomness,
            priority,
            plausibility,
        };
        let key = Key::new(t, label, index, &window, steering)?;
        check_members(&key.label, &candidates, n)?;
        let density = DensityKey::new(&key.label, candidates, source, targets, refine)?;
        Ok(Key {
            density: Some(Box::new(density)),
            arrival_velocity,
            ..key
        })
    }

    pub(super) fn rank(&self) -> (i32, u64, u32) {
        (self.priority, self.start_step, self.index)
    }

    /// Progress through the keyframe at the end of `step`.
    #[inline]
    pub(super) fn progress(&self, step: u64) -> f32 {
        (step + 1 - self.start_step) as f32 / (self.end_step - self.start_step) as f32
    }

    /// The physics weight `s_i` of `step` (at its end) for a member whose
    /// window ends at step `end` (the key's, or a staggered member's own). A
    /// soft landing meets two end conditions, position and velocity, so
    /// physics must be off for its last two steps: its weight reaches 0 one
    /// step early.
    #[inline]
    pub(super) fn physics_weight_until(&self, step: u64, end: u64) -> f32 {
        let early = self.arrival_velocity.is_some() as u64;
        let x = (step + 1 + early - self.start_step) as f32 / (end - self.start_step) as f32;
        self.scaling.physics_weight(x)
    }

    /// The constant steering of member `m` when a density leaf steers it.
    #[inline]
    pub(super) fn leaf_steer(&self, m: usize) -> Option<Vec3> {
        self.density
            .as_ref()
            .filter(|d| d.grouped())
            .map(|d| d.steer[m])
    }

    /// Whether member `m` lands exactly on its destination on the last step.
    #[inline]
    pub(super) fn snaps(&self, m: usize) -> bool {
        self.density
            .as_ref()
            .is_none_or(|d| !d.grouped() || d.single[m])
    }

    /// Member `m`'s temporary target at progress `x` (keys with a morph,
    /// once started): the one-particle reference of the kernel's lanes.
    #[cfg(test)]
    pub(super) fn temporary_target(&self, m: usize, x: f32) -> Vec3 {
        let (i, f) = morph::knot_interval(x);
        let (a, b) = (self.knot(i, m), self.knot(i + 1, m));
        a + (b - a) * f
    }

    /// How fast member `m`'s temporary target moves at progress `x`, m/s
    /// (the one-particle reference of the kernel's lanes).
    #[cfg(test)]
    pub(super) fn temporary_velocity(&self, m: usize, x: f32, dt: f32) -> Vec3 {
        let (i, _) = morph::knot_interval(x);
        (self.knot(i + 1, m) - self.knot(i, m)) * self.knot_rate(dt)
    }

    /// Give each member its own end step when a staggered key starts (its
    /// destinations matched, its members where they are now): member `i`
    /// ends `spread·(1 − q_i)` before the key, `q_i` its rank by the
    /// stagger's ordering (ties by member), at least one step after the start.
    pub(super) fn start_stagger(&mut self, seed: u64, particles: &Particles, dt: f32) {
        let Some(s) = self.stagger else {
            return;
        };
        let n = self.members.len();
        let value = |m: usize| -> f64 {
            let i = self.members[m] as usize;
            match s.by {
                StaggerBy::Axis(a) => self.targets[m][a] as f64,
                StaggerBy::Distance => particles.position[i].distance(self.targets[m]) as f64,
                StaggerBy::Random => rng::Stream::new(
                    seed,
                    particles.id[i] as u64,
                    0,
                    rng::key(Purpose::Stagger, self.index),
                )
                .uniform() as f64,
            }
        };
        let values: Vec<f64> = (0..n).map(value).collect();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
        let spread_steps = (s.spread / dt) as f64;
        let mut ends = vec![self.end_step; n];
        for (rank, &m) in order.iter().enumerate() {
            let q = if n > 1 {
                rank as f64 / (n - 1) as f64
            } else {
                1.0
            };
            let q = if s.reverse { 1.0 - q } else { q };
            let early = (spread_steps * (1.0 - q)).round() as u64;
            ends[m] = self.end_step.saturating_sub(early).max(self.start_step + 1);
        }
        self.ends = ends;
    }

    /// Member `m`'s own end step.
    #[inline(always)]
    pub(super) fn end_of(&self, m: usize) -> u64 {
        self.ends.get(m).copied().unwrap_or(self.end_step)
    }

    /// Knot intervals per second: a temporary target crosses one interval
    /// in `1 / SEGMENTS` of the window.
    #[inline(always)]
    pub(super) fn knot_rate(&self, dt: f32) -> f32 {
        morph::SEGMENTS as f32 / ((self.end_step - self.start_step) as f32 * dt)
    }

    /// Knot `c` of member `m` (a morph, once started).
    #[inline(always)]
    pub(super) fn knot(&self, c: usize, m: usize) -> Vec3 {
        self.knots[c * self.members.len() + m]
    }

    /// Knot `c` of the `len` members from `m` on.
    #[inline(always)]
    pub(super) fn knot_run(&self, c: usize, m: usize, len: usize) -> &[Vec3] {
        let at = c * self.members.len() + m;
        &self.knots[at..at + len]
    }

    /// Make a morph's temporary-target knots and members' routes around
    /// `colliders` when the key starts, from where the members are now, for
    /// every member not in `asleep` (a shard's particles it will not step
    /// again; their knots stay zero). Stored knot by knot
    /// (`knots[c·members + m]`), so a block of consecutive members reads
    /// each knot as one contiguous run. A key without a morph keeps knots
    /// only when some member's straight path is blocked ([`crate::route`]);
    /// staggered, density and velocity keys do not route. Returns which
    /// members follow a route (empty when none does).
    pub(super) fn start_paths(
        &mut self,
        particles: &Particles,
        colliders: &[Collider],
        asleep: impl Fn(u32) -> bool + Sync,
    ) -> Vec<bool> {
        let routes = self.stagger.is_none() && self.density.is_none() && self.velocity.is_none();
        let avoid = self.avoid.filter(|_| routes && !colliders.is_empty());
        if self.morph.is_none() && avoid.is_none() {
            return Vec::new();
        }
        let per = morph::SEGMENTS + 1;
        let (morph, members, targets) = (&self.morph, &self.members, &self.targets);
        let (scaling, soft) = (self.scaling, self.arrival_velocity.is_some());
        // Chunks of members in parallel, each knot by knot; then one copy
        // per chunk and knot into the key's layout.
        const CHUNK: usize = 2048;
        let chunks: Vec<(Vec<Vec3>, Vec<bool>)> = members
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(b, chunk)| {
                let mut local = vec![Vec3::ZERO; chunk.len() * per];
                let mut routed = vec![false; chunk.len()];
                let mut k = [Vec3::ZERO; morph::SEGMENTS + 1];
                for (j, &i) in chunk.iter().enumerate() {
                    if asleep(i) {
                        continue;
                    }
                    let (p, d) = (particles.position[i as usize], targets[b * CHUNK + j]);
                    match morph {
                        Some(morph) => morph::knots(morph, scaling, p, d, &mut k),
                        None => route::straight(p, d, soft, &mut k),
                    }
                    if let Some(a) = avoid {
                        routed[j] = route::blocked(colliders, &k, a.clearance);
                        if routed[j] {
                            route::bend(colliders, &mut k, a.clearance);
                        }
                    }
                    for (c, &q) in k.iter().enumerate() {
                        local[c * chunk.len() + j] = q;
                    }
                }
                (local, routed)
            })
            .collect();
        let mut routed: Vec<bool> = chunks.iter().flat_map(|(_, r)| r.iter().copied()).collect();
        if !routed.contains(&true) {
            routed = Vec::new();
            if morph.is_none() {
                // Nobody routes: the ordinary plan, and no knots to carry.
                return routed;
            }
        }
        if morph.is_none() {
            self.routed.clone_from(&routed);
        }
        let mut knots = Vec::with_capacity(members.len() * per);
        for c in 0..per {
            for (local, _) in &chunks {
                let len = local.len() / per;
                knots.extend_from_slice(&local[c * len..(c + 1) * len]);
            }
        }
        self.knots = knots;
        routed
    }

    /// Where plausibility's `g(d)` aims for member `m`.
    #[inline]
    pub(super) fn aim(&self, m: usize) -> Vec3 {
        match &self.density {
            Some(d) if d.grouped() => d.aim[m],
            _ => self.targets[m],
        }
    }

    /// The next step at or after `after` at which this key re-draws paths.
    pub(super) fn next_window(&self, after: u64) -> Option<u64> {
        let l = self.plausibility?.lookahead as u64;
        let w = if after <= self.start_step {
            self.start_step
        } else {
            self.start_step + (after - self.start_step).div_ceil(l) * l
        };
        (w < self.end_step).then_some(w)
    }

    /// Match deferred destinations (and their colours) to the members, from
    /// where the particles are now: done when the keyframe starts. `Err`
    /// when `stop` ended the matching (the run is being interrupted).
    pub(super) fn resolve_pending(
        &mut self,
        seed: u64,
        particles: &Particles,
        stop: &dyn Fn() -> bool,
    ) -> Result<(), SimError> {
        let Some((points, colors, assignment)) = self.pending.take() else {
            return Ok(());
        };
        let chosen = resolve_targets(
            seed,
            self.index,
            &self.members,
            &points,
            assignment,
            &particles.position,
            stop,
        )
        .ok_or(SimError::Stopped)?;
        self.targets = chosen.iter().map(|&j| points[j as usize]).collect();
        self.colors = colors.map(|c| {
            let to = chosen.iter().map(|&j| c[j as usize]).collect();
            let from = self
                .members
                .iter()
                .map(|&i| particles.color[i as usize])
                .collect();
            (to, from)
        });
        Ok(())
    }

    /// Sum the key up when its steering ends (key number `k`, with the
    /// control table of the step just taken): for a density key the count
    /// guarantee and where each member landed, then the measured paths of
    /// the members this run owns.
    pub(super) fn finish(
        &mut self,
        k: u32,
        control: &[Control],
        owned: &std::ops::Range<usize>,
        position: &mut [Vec3],
        acc: &[PathAcc],
    ) {
        let steered_by_k = |i: u32| control[i as usize].key == k;
        let owned = |i: u32| owned.contains(&(i as usize));
        let sums = &mut self.stats.sums;
        if let Some(d) = self.density.as_deref_mut() {
            sums.region_counts = d.land(
                &self.members,
                &mut self.targets,
                position,
                &steered_by_k,
                &owned,
                &mut sums.corrections,
            );
            self.stats.density = Some(d.stats.clone());
        }
        for &i in &self.members {
            if !(self.measure && steered_by_k(i) && owned(i)) {
                continue;
            }
            let a = acc[i as usize];
            sums.steered += 1;
            sums.touched += a.touched as u64;
            sums.velocity_change += plausibility::fixed(a.dv as f64);
            sums.rated += a.rated as u64;
            sums.morph_sqdist += plausibility::fixed(a.sq as f64);
        }
        sums.steps = sums.steered * (self.end_step - self.start_step);
        self.stats.finished = true;
        self.stats.path = self.measure.then(|| PathStats {
            morph_mean_sqdist: self.morph.as_ref().map(|_| 0.0),
            ..PathStats::default()
        });
        self.stats.derive();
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
    stop: &dyn Fn() -> bool,
) -> Option<Vec<u32>> {
    let purpose = rng::key(Purpose::Assign, index);
    Some(match assignment {
        Assignment::InOrder if points.len() >= members.len() => (0..members.len() as u32).collect(),
        Assignment::InOrder | Assignment::Random => {
            assign::fit_indices(points.len(), members.len(), seed, purpose)
        }
        Assignment::Nearest => {
            let chosen = assign::fit_indices(points.len(), members.len(), seed, purpose);
            let dest: Vec<Vec3> = chosen.iter().map(|&j| points[j as usize]).collect();
            let src: Vec<Vec3> = members.iter().map(|&i| positions[i as usize]).collect();
            assign::nearest_until(&src, &dest, stop)?
                .iter()
                .map(|&k| chosen[k as usize])
                .collect()
        }
    })
}
