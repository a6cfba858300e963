//! The step kernel: advances particles through the steps during which the
//! control table is constant. A child module of `solver` so it can read the
//! solver's private key and control tables.

use super::keys::Key;
use super::paths::{Choice, PathContext};
use super::{Control, Simulation, DORMANT, NONE};
use crate::colliders::{plane_distance, plane_normal, Collider, ColliderShape};
use crate::forces::ForceField;
use crate::keyframe::Hold;
use crate::morph;
use crate::motion::PoseTrack;
use crate::particles::Particles;
use crate::plausibility::{velocity_change, PathAcc, Plausibility, Rating, V_MIN};
use crate::rng::{self, Purpose, Stream};
use glam::Vec3;
use rayon::prelude::*;

/// Particles processed together by one task at most: enough to amortise
/// scheduling, few enough that small runs still spread over every thread.
const CHUNK: usize = 4096;

/// Particles advanced together through all steps of an [`integrate`] call,
/// held as separate x, y, z arrays on the stack (about 20 KiB, inside L1) so
/// the per-step loops vectorise over particles. A particle's own steps form
/// a dependent chain; independent particles side by side fill the SIMD lanes.
///
/// [`integrate`]: Simulation::integrate
pub(super) const LANES: usize = 256;

/// What every particle of a run shares.
struct Env<'a> {
    dt: f32,
    field: &'a ForceField,
    colliders: &'a [Collider],
    keys: &'a [Key],
    /// Births and deaths, in runs whose population changes, and the
    /// particles born or dying inside this stretch (ascending): free ones
    /// are stepped only while alive.
    life: Option<(&'a crate::life::LifeSteps, &'a [u32])>,
}

/// The steering constants of one step of a key, the same for all its
/// members: hoisted out of the per-particle loop, and shared by the solver
/// and plausibility's look-ahead so both compute the same bits.
#[derive(Clone, Copy)]
struct Plan {
    /// Time at the start of the step (forces), s.
    t: f32,
    /// The step, s.
    dt: f32,
    /// Steps left including this one (`k`).
    left: u64,
    /// Steps the plan aims ahead (`h ≤ k`): `k` but for a morph's members,
    /// which aim at their temporary target `h` steps ahead while `h < k`.
    ahead: u64,
    /// `h·dt`.
    kdt: f32,
    /// `2 / (dt² h (h+1))`: the arrival plan's gain.
    gain: f32,
    /// A soft landing `h` steps ahead on `T` moving at `u` (a morph's
    /// temporary target, or the destination and the arrival velocity):
    /// `f = (T - p - h dt v)·track_p - (u - v)·track_v` with
    /// `track_p = 6 / (dt² h (h+1))`, `track_v = 2 / (h dt)`, the first
    /// acceleration of [`soft_landing_acceleration`](crate::keyframe::soft_landing_acceleration).
    track_p: f32,
    /// See `track_p`.
    track_v: f32,
    /// `kdt`, `gain`, `track_p`, `track_v` of the plan `k` steps ahead (the
    /// destination): what a key's members that do not follow a route use
    /// while the others track theirs, the same bits as when nobody tracks.
    direct: [f32; 4],
    /// The physics weight `s_i` at the end of the step, per axis: a flat
    /// morph keeps `1 − confine` of it across its plane (z), so confined
    /// particles stay on the plane its shapes lie in.
    s_axes: [f32; 3],
}

impl Plan {
    #[inline(always)]
    fn new(key: &Key, step: u64, dt: f32) -> Plan {
        Plan::until(key, step, key.end_step, dt)
    }

    /// The plan of a member whose own window ends at step `end` (a
    /// staggered arrival; `Plan::new` is the key's own end).
    #[inline(always)]
    fn until(key: &Key, step: u64, end: u64, dt: f32) -> Plan {
        let left = end.saturating_sub(step);
        let ahead = if key.knots.is_empty() {
            left
        } else {
            morph::horizon(key.confine, left, step - key.start_step, dt)
        };
        let s = key.physics_weight_until(step, end);
        let across = if key.planar { 1.0 - key.confine } else { 1.0 };
        let constants = |h: f32| {
            [
                h * dt,
                2.0 / (dt * dt * h * (h + 1.0)),
                6.0 / (dt * dt * h * (h + 1.0)),
                2.0 / (h * dt),
            ]
        };
        let [kdt, gain, track_p, track_v] = constants(ahead as f32);
        Plan {
            t: step as f32 * dt,
            dt,
            left,
            ahead,
            kdt,
            gain,
            track_p,
            track_v,
            direct: if key.routed.is_empty() {
                [0.0; 4]
            } else {
                constants(left as f32)
            },
            s_axes: [s, s, s * across],
        }
    }

    /// Whether the plan aims at a temporary target rather than the destination.
    #[inline(always)]
    fn tracks(&self) -> bool {
        self.ahead < self.left
    }

    /// The soft-landing (tracking) acceleration toward `t` moving at `u`
    /// (see `track_p`), on one axis (`f32`) or all three (`Vec3`).
    #[inline(always)]
    fn soft<T: Axis>(&self, t: T, p: T, v: T, u: T) -> T {
        soft(self.kdt, self.track_p, self.track_v, t, p, v, u)
    }

    /// [`arrival_acceleration`](crate::keyframe::arrival_acceleration) with
    /// its divisions hoisted: `(p_h - p - h v dt) · 2 / (dt² h (h+1))`.
    #[inline(always)]
    fn firm<T: Axis>(&self, t: T, p: T, v: T) -> T {
        (t - p - v * self.kdt) * self.gain
    }

    /// One axis of the plan to the destination `d` (soft landing at `va`,
    /// or free) for a member that does not follow its route while the
    /// others track: the expressions of the untracked loops on the direct
    /// constants, so the same bits.
    #[inline(always)]
    fn direct_plan(&self, va: Option<f32>, d: f32, p: f32, v: f32) -> f32 {
        let [kdt, gain, track_p, track_v] = self.direct;
        match va {
            Some(u) => soft(kdt, track_p, track_v, d, p, v, u),
            None => (d - p - v * kdt) * gain,
        }
    }
}

/// What the plan's formulas take: a number or a vector.
trait Axis: Copy + std::ops::Sub<Output = Self> + std::ops::Mul<f32, Output = Self> {}
impl Axis for f32 {}
impl Axis for Vec3 {}

/// `(t − p − kdt·v)·track_p − (u − v)·track_v`: the soft-landing plan's first
/// acceleration ([`soft_landing_acceleration`](crate::keyframe::soft_landing_acceleration))
/// with its divisions hoisted.
#[inline(always)]
fn soft<T: Axis>(kdt: f32, track_p: f32, track_v: f32, t: T, p: T, v: T, u: T) -> T {
    (t - p - v * kdt) * track_p - (u - v) * track_v
}

type Axes = [[f32; LANES]; 3];

/// What a steered step adds up besides moving the lanes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Track {
    /// Nothing.
    Off,
    /// The key's path sums ([`PathAcc`], f32).
    Path,
    /// A plausibility candidate's rating terms (f64, as [`Rating`]).
    Rating,
}

/// The stack scratch of one block of particles.
struct Lanes {
    p: Axes,
    v: Axes,
    a: Axes,
    /// Velocity before the step (path measurement).
    before: Axes,
    target: Axes,
    /// Where a morph's members aim this step: their temporary targets, and
    /// how fast those move.
    track: Axes,
    track_u: Axes,
    /// A morph's temporary targets at the end of this step (measurement).
    aim_now: Axes,
    /// Knots `knot_lo`, `+1`, `+2` of each lane's member (a morph), and
    /// `knot_lo` (`usize::MAX`: none loaded for these lanes).
    knots: [Axes; 3],
    knot_lo: usize,
    /// Whether each lane's member follows its route (keys that route).
    routed: [bool; LANES],
    steer: Axes,
    /// Each lane's member index in its key.
    member: [u32; LANES],
    r: [f32; LANES],
    lands: [bool; LANES],
    dv: [f32; LANES],
    sq: [f32; LANES],
    rated: [u32; LANES],
    touched: [u32; LANES],
    /// Plausibility: start state, aim and rating sums of each lane, and
    /// its draws.
    p0: Axes,
    v0: Axes,
    aim: Axes,
    rdv: [f64; LANES],
    rsq: [f64; LANES],
    draws: [Stream; LANES],
}

thread_local! {
    /// Each thread's block scratch, made once: zeroing 20 KiB per task
    /// would cost more than the transposition it serves.
    static SCRATCH: std::cell::RefCell<Box<Lanes>> = std::cell::RefCell::new(Box::new(Lanes::new()));
}

impl Lanes {
    fn new() -> Self {
        let z = [[0.0; LANES]; 3];
        Lanes {
            p: z,
            v: z,
            a: z,
            before: z,
            target: z,
            track: z,
            track_u: z,
            aim_now: z,
            knots: [z; 3],
            knot_lo: usize::MAX,
            routed: [false; LANES],
            steer: z,
            member: [0; LANES],
            r: [0.0; LANES],
            lands: [false; LANES],
            dv: [0.0; LANES],
            sq: [0.0; LANES],
            rated: [0; LANES],
            touched: [0; LANES],
            p0: z,
            v0: z,
            aim: z,
            rdv: [0.0; LANES],
            rsq: [0.0; LANES],
            draws: std::array::from_fn(|_| Stream::new(0, 0, 0, 0)),
        }
    }
}

#[inline(always)]
fn load(axes: &mut Axes, from: &[Vec3]) {
    let n = from.len().min(LANES);
    let (from, [x, y, z]) = (&from[..n], axes);
    let (x, y, z) = (&mut x[..n], &mut y[..n], &mut z[..n]);
    for j in 0..n {
        (x[j], y[j], z[j]) = (from[j].x, from[j].y, from[j].z);
    }
}

#[inline(always)]
fn store(axes: &Axes, to: &mut [Vec3]) {
    let n = to.len().min(LANES);
    let (to, [x, y, z]) = (&mut to[..n], axes);
    let (x, y, z) = (&x[..n], &y[..n], &z[..n]);
    for j in 0..n {
        to[j] = Vec3::new(x[j], y[j], z[j]);
    }
}

#[inline(always)]
fn get(axes: &Axes, j: usize) -> Vec3 {
    Vec3::new(axes[0][j], axes[1][j], axes[2][j])
}

#[inline(always)]
fn set(axes: &mut Axes, j: usize, q: Vec3) {
    (axes[0][j], axes[1][j], axes[2][j]) = (q.x, q.y, q.z);
}

/// `a = F(p, v, t)` for the first `n` lanes.
#[inline(always)]
fn forces(field: &ForceField, l: &mut Lanes, n: usize, t: f32) {
    let [ax, ay, az] = &mut l.a;
    field.acceleration_lanes(
        [&l.p[0][..n], &l.p[1][..n], &l.p[2][..n]],
        [&l.v[0][..n], &l.v[1][..n], &l.v[2][..n]],
        t,
        [&mut ax[..n], &mut ay[..n], &mut az[..n]],
    );
}

/// `v += a·dt; p += v·dt` for the first `n` lanes.
#[inline(always)]
fn euler(l: &mut Lanes, n: usize, dt: f32) {
    for k in 0..3 {
        let (p, v, a) = (&mut l.p[k][..n], &mut l.v[k][..n], &l.a[k][..n]);
        for j in 0..n {
            v[j] += a[j] * dt;
            p[j] += v[j] * dt;
        }
    }
}

/// Resolve every collider for the first `n` lanes, in order; returns through
/// `touched` which lanes were in contact.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // a lane loop: kept as written (it vectorises)
fn collide(colliders: &[Collider], l: &mut Lanes, n: usize, measure: bool) {
    if colliders.is_empty() {
        return;
    }
    // Collider by collider over the lanes: each particle still meets them
    // in order. A plane first finds, for all lanes at once, which particles
    // are below it, with the distance `resolve` computes (the same
    // function, so the same decisions); only those go through `resolve`,
    // which leaves every other particle as it is.
    let mut touched = [0u32; LANES];
    let mut below = [false; LANES];
    for c in colliders {
        let candidates: &[bool] = match c.shape {
            ColliderShape::Plane { point, normal } => {
                let m = plane_normal(normal);
                for (j, b) in below[..n].iter_mut().enumerate() {
                    *b = plane_distance(get(&l.p, j), point, m) < 0.0;
                }
                &below[..n]
            }
            _ => &[true; LANES][..n],
        };
        for (j, _) in candidates.iter().enumerate().filter(|(_, &c)| c) {
            let (mut p, mut v) = (get(&l.p, j), get(&l.v, j));
            if c.resolve(&mut p, &mut v) {
                set(&mut l.p, j, p);
                set(&mut l.v, j, v);
                touched[j] = 1;
            }
        }
    }
    if measure {
        for j in 0..n {
            l.touched[j] |= touched[j];
        }
    }
}

impl Simulation {
    /// Integrate steps `[from, to)` during which the control table is constant.
    ///
    /// Particles are independent within a step, so each block of [`LANES`]
    /// consecutive particles under the same key is taken through all the
    /// steps while it sits in L1; the arithmetic per particle is the same
    /// whatever the chunking, hence the same bits on any thread count.
    pub(super) fn integrate(&mut self, from: u64, to: u64) {
        let env = Env {
            dt: self.dt,
            field: &self.field,
            colliders: &self.colliders,
            keys: &self.keys,
            life: self.life.as_ref().map(|l| (&l.steps, &l.changing[..])),
        };
        let stop = self.stop;
        let n = self.control.len();
        // About eight tasks per thread, in whole blocks, so that small runs
        // spread over every thread too.
        let chunk = (n / (8 * rayon::current_num_threads()).max(1))
            .next_multiple_of(LANES)
            .clamp(LANES, CHUNK);
        let elapsed = (to - from) as f32 * env.dt;
        let p = &mut self.particles;
        // Path sums exist only while some keyframe measures (then for all).
        let accs: Vec<&mut [PathAcc]> = if self.acc.is_empty() {
            (0..n.div_ceil(chunk))
                .map(|_| <&mut [PathAcc]>::default())
                .collect()
        } else {
            self.acc.chunks_mut(chunk).collect()
        };
        p.position
            .par_chunks_mut(chunk)
            .zip(p.velocity.par_chunks_mut(chunk))
            .zip(p.age.par_chunks_mut(chunk))
            .zip(accs)
            .zip(self.control.par_chunks(chunk))
            .enumerate()
            .for_each(|(ci, ((((pos, vel), age), acc), ctl))| {
                SCRATCH.with_borrow_mut(|lanes| {
                    // Most chunks lie under one key: then blocks are whole
                    // LANES, found without a scan (the fold vectorises).
                    let first = ctl[0].key;
                    let uniform = ctl.iter().fold(0, |x, c| x | (c.key ^ first)) == 0;
                    let mut a = 0;
                    while a < ctl.len() {
                        if super::stopped(stop) {
                            return; // the frame fails; the state is not used
                        }
                        // A block: consecutive particles under one key.
                        let key = ctl[a].key;
                        let end = (a + LANES).min(ctl.len());
                        let b = if uniform {
                            end
                        } else {
                            ctl[a..end]
                                .iter()
                                .position(|c| c.key != key)
                                .map_or(end, |x| a + x)
                        };
                        if key != DORMANT {
                            let first = ci * chunk + a;
                            // Free particles born or dying inside the stretch.
                            let changing = (key == NONE)
                                .then(|| env.life.filter(|(_, c)| changes(c, first..first + b - a)))
                                .flatten()
                                .map(|(l, _)| l);
                            advance_block(
                                &env,
                                lanes,
                                &mut pos[a..b],
                                &mut vel[a..b],
                                if acc.is_empty() {
                                    &mut []
                                } else {
                                    &mut acc[a..b]
                                },
                                &ctl[a..b],
                                (from, to),
                                changing.map(|l| (l, first)),
                            );
                            match changing {
                                None => age[a..b].iter_mut().for_each(|x| *x += elapsed),
                                Some(l) => {
                                    for (j, x) in age[a..b].iter_mut().enumerate() {
                                        *x += alive_steps(l, first + j, from, to) as f32 * env.dt;
                                    }
                                }
                            }
                        }
                        a = b;
                    }
                })
            });
    }
}

/// Whether any of particles `range` is among `changing` (ascending).
fn changes(changing: &[u32], range: std::ops::Range<usize>) -> bool {
    let k = changing.partition_point(|&i| (i as usize) < range.start);
    changing.get(k).is_some_and(|&i| (i as usize) < range.end)
}

/// How many of steps `[from, to)` particle `i` is alive for.
fn alive_steps(l: &crate::life::LifeSteps, i: usize, from: u64, to: u64) -> u64 {
    l.death[i].min(to).saturating_sub(l.birth[i].max(from))
}

/// Take a block of at most [`LANES`] particles under one control key (not
/// [`DORMANT`]) through steps `[from, to)`. With `changing` (free particles
/// some of which are born or die inside the steps: the births and deaths
/// and the block's first index), a step leaves the particles not alive at
/// it as they were.
#[allow(clippy::too_many_arguments)]
fn advance_block(
    env: &Env<'_>,
    l: &mut Lanes,
    pos: &mut [Vec3],
    vel: &mut [Vec3],
    acc: &mut [PathAcc],
    ctl: &[Control],
    (from, to): (u64, u64),
    changing: Option<(&crate::life::LifeSteps, usize)>,
) {
    let n = pos.len();
    let dt = env.dt;
    load(&mut l.p, pos);
    load(&mut l.v, vel);
    let key = match ctl[0].key {
        NONE => None,
        k => Some(&env.keys[k as usize]),
    };
    let Some(key) = key else {
        for step in from..to {
            let kept = changing.map(|_| (l.p, l.v));
            match env.field.linear_only() {
                // `a = c - l·v; v += a·dt; p += v·dt` in one pass.
                Some((c, lin)) => {
                    for k in 0..3 {
                        let (p, v) = (&mut l.p[k][..n], &mut l.v[k][..n]);
                        let c = c[k];
                        for j in 0..n {
                            v[j] += (c - lin * v[j]) * dt;
                            p[j] += v[j] * dt;
                        }
                    }
                }
                None => {
                    forces(env.field, l, n, step as f32 * dt);
                    euler(l, n, dt);
                }
            }
            collide(env.colliders, l, n, false);
            if let (Some((life, first)), Some((p, v))) = (changing, kept) {
                for j in (0..n).filter(|&j| !life.alive(first + j, step)) {
                    set(&mut l.p, j, get(&p, j));
                    set(&mut l.v, j, get(&v, j));
                }
            }
        }
        store(&l.p, pos);
        store(&l.v, vel);
        return;
    };
    let leaf = key.density.as_ref().is_some_and(|d| d.grouped());
    {
        let (ctl, [tx, ty, tz]) = (&ctl[..n], &mut l.target);
        let (tx, ty, tz, r) = (&mut tx[..n], &mut ty[..n], &mut tz[..n], &mut l.r[..n]);
        for j in 0..n {
            let m = ctl[j].member as usize;
            let t = key.targets[m];
            (tx[j], ty[j], tz[j], r[j]) = (t.x, t.y, t.z, key.r[m]);
            l.member[j] = m as u32;
        }
        if !key.routed.is_empty() {
            for j in 0..n {
                l.routed[j] = key.routed[l.member[j] as usize];
            }
        }
    }
    l.knot_lo = usize::MAX;
    if key.density.is_none() {
        l.lands[..n].fill(true);
    } else {
        for (j, c) in ctl.iter().enumerate() {
            let m = c.member as usize;
            l.lands[j] = key.snaps(m);
            if let Some(f) = key.leaf_steer(m) {
                set(&mut l.steer, j, f);
            }
        }
    }
    let measure = key.measure && from < key.end_step;
    if measure {
        for (j, a) in acc.iter().enumerate() {
            (l.dv[j], l.sq[j], l.rated[j], l.touched[j]) = (a.dv, a.sq, a.rated, a.touched);
        }
    }
    for step in from..to {
        if step < key.end_step {
            let track = if measure { Track::Path } else { Track::Off };
            steer_lanes(env, key, leaf, l, n, step, track);
        } else {
            hold_lanes(env, key, l, n, step);
        }
    }
    if measure {
        for (j, a) in acc.iter_mut().enumerate() {
            *a = PathAcc {
                dv: l.dv[j],
                sq: l.sq[j],
                rated: l.rated[j],
                touched: l.touched[j],
            };
        }
    }
    store(&l.p, pos);
    store(&l.v, vel);
}

/// One steered step of the first `n` lanes: the lane-wise twin of
/// [`steered_step`], bit for bit.
#[inline(always)]
fn steer_lanes(
    env: &Env<'_>,
    key: &Key,
    leaf: bool,
    l: &mut Lanes,
    n: usize,
    step: u64,
    track: Track,
) {
    if !key.ends.is_empty() {
        return stagger_lanes(env, key, l, n, step, track);
    }
    if let Some(to) = key.velocity {
        return velocity_lanes(env, key, l, n, step, track, to);
    }
    let dt = env.dt;
    let plan = Plan::new(key, step, dt);
    let measure = track != Track::Off;
    if measure {
        l.before = l.v;
    }
    let tracks = plan.tracks();
    let measure_morph = measure && key.morph.is_some();
    if !key.knots.is_empty() && (tracks || measure_morph) {
        morph_targets(key, l, n, step, &plan, measure_morph);
    }
    // Past the last step's position-only plan, a soft landing is the
    // tracking plan with the destination as its target, at rest or moving at
    // the arrival velocity: one formula, so one fused pass for all.
    let soft = match key.arrival_velocity {
        Some(va) if !tracks && plan.left > 1 => Some(va),
        _ => None,
    };
    if let (false, true, Some((c, lin))) = (leaf, plan.left > 1, env.field.linear_only()) {
        // The common case in one pass per axis: a linear force field and the
        // member's own plan, `v += (r s (c - l v) + f) dt; p += v dt`.
        let r = &l.r[..n];
        for k in 0..3 {
            let (c, s) = (c[k], plan.s_axes[k]);
            let (p, v) = (&mut l.p[k][..n], &mut l.v[k][..n]);
            if tracks && !key.routed.is_empty() {
                let (t, u, d) = (&l.track[k][..n], &l.track_u[k][..n], &l.target[k][..n]);
                let (routed, va) = (&l.routed[..n], key.arrival_velocity.map(|va| va[k]));
                for j in 0..n {
                    let a = c - lin * v[j];
                    let f = if routed[j] {
                        plan.soft(t[j], p[j], v[j], u[j])
                    } else {
                        plan.direct_plan(va, d[j], p[j], v[j])
                    };
                    v[j] += (r[j] * s * a + f) * dt;
                    p[j] += v[j] * dt;
                }
            } else if tracks {
                let (t, u) = (&l.track[k][..n], &l.track_u[k][..n]);
                for j in 0..n {
                    let a = c - lin * v[j];
                    let f = plan.soft(t[j], p[j], v[j], u[j]);
                    v[j] += (r[j] * s * a + f) * dt;
                    p[j] += v[j] * dt;
                }
            } else if let Some(va) = soft {
                let (t, u) = (&l.target[k][..n], va[k]);
                for j in 0..n {
                    let a = c - lin * v[j];
                    let f = plan.soft(t[j], p[j], v[j], u);
                    v[j] += (r[j] * s * a + f) * dt;
                    p[j] += v[j] * dt;
                }
            } else {
                let t = &l.target[k][..n];
                for j in 0..n {
                    let a = c - lin * v[j];
                    let f = plan.firm(t[j], p[j], v[j]);
                    v[j] += (r[j] * s * a + f) * dt;
                    p[j] += v[j] * dt;
                }
            }
        }
        collide(env.colliders, l, n, measure);
        track_lanes(key, l, n, track);
        return;
    }
    if !leaf {
        for k in 0..3 {
            let (p, v, f) = (&l.p[k][..n], &l.v[k][..n], &mut l.steer[k][..n]);
            if tracks && !key.routed.is_empty() {
                let (t, u, d) = (&l.track[k][..n], &l.track_u[k][..n], &l.target[k][..n]);
                let (routed, va) = (&l.routed[..n], key.arrival_velocity.map(|va| va[k]));
                for j in 0..n {
                    f[j] = if routed[j] {
                        plan.soft(t[j], p[j], v[j], u[j])
                    } else {
                        plan.direct_plan(va, d[j], p[j], v[j])
                    };
                }
            } else if tracks {
                let (t, u) = (&l.track[k][..n], &l.track_u[k][..n]);
                for j in 0..n {
                    f[j] = plan.soft(t[j], p[j], v[j], u[j]);
                }
            } else if let Some(va) = soft {
                let (t, u) = (&l.target[k][..n], va[k]);
                for j in 0..n {
                    f[j] = plan.soft(t[j], p[j], v[j], u);
                }
            } else {
                let t = &l.target[k][..n];
                for j in 0..n {
                    f[j] = plan.firm(t[j], p[j], v[j]);
                }
            }
        }
    }
    if plan.left == 1 {
        // The last step: the plan lands on the target; snap there (see
        // `steered_step`), no contacts.
        for k in 0..3 {
            let (p, v, t, f) = (
                &mut l.p[k][..n],
                &mut l.v[k][..n],
                &l.target[k][..n],
                &l.steer[k][..n],
            );
            let lands = &l.lands[..n];
            for j in 0..n {
                v[j] += f[j] * dt;
                p[j] = if lands[j] { t[j] } else { p[j] + v[j] * dt };
            }
        }
    } else {
        forces(env.field, l, n, plan.t);
        let r = &l.r[..n];
        for k in 0..3 {
            let s = plan.s_axes[k];
            let (p, v, a, f) = (
                &mut l.p[k][..n],
                &mut l.v[k][..n],
                &l.a[k][..n],
                &l.steer[k][..n],
            );
            for j in 0..n {
                v[j] += (r[j] * s * a[j] + f[j]) * dt;
                p[j] += v[j] * dt;
            }
        }
        collide(env.colliders, l, n, measure);
    }
    track_lanes(key, l, n, track);
}

/// A morph key's temporary targets for the first `n` lanes this step: where
/// each member aims (`track`, `plan.ahead` steps on) when the plan tracks,
/// and where it should be at the end of the step (`aim_now`) when paths are
/// measured or rated. Knots come from the block's cache of three per lane,
/// reloaded when the step's knot interval leaves it (every other interval),
/// so the per-step work is a vectorised blend in L1 rather than a gather
/// from the key's knot array; an aim further ahead than the cache reaches
/// (knot intervals shorter than the look-ahead) is gathered directly.
#[inline(always)]
fn morph_targets(key: &Key, l: &mut Lanes, n: usize, step: u64, plan: &Plan, now: bool) {
    let (i_now, f_now) = morph::knot_interval(key.progress(step));
    if !(l.knot_lo..=l.knot_lo.saturating_add(1)).contains(&i_now) {
        let lo = i_now;
        // Blocks are mostly consecutive members: then each knot is one run.
        let first = l.member[0] as usize;
        let run = l.member[..n]
            .iter()
            .enumerate()
            .all(|(j, &m)| m as usize == first + j);
        for (c, axes) in l.knots.iter_mut().enumerate() {
            let c = (lo + c).min(morph::SEGMENTS);
            if run {
                load(axes, key.knot_run(c, first, n));
            } else {
                for j in 0..n {
                    set(axes, j, key.knot(c, l.member[j] as usize));
                }
            }
        }
        l.knot_lo = lo;
    }
    let now_blend = |l: &mut Lanes, c: usize, f: f32| {
        let ([a, b], out) = ([&l.knots[c], &l.knots[c + 1]], &mut l.aim_now);
        for k in 0..3 {
            let (a, b, o) = (&a[k][..n], &b[k][..n], &mut out[k][..n]);
            for j in 0..n {
                o[j] = a[j] + (b[j] - a[j]) * f;
            }
        }
    };
    if now {
        now_blend(l, i_now - l.knot_lo, f_now);
    }
    if plan.tracks() {
        let (i, f) = morph::knot_interval(key.progress(step + plan.ahead - 1));
        let rate = key.knot_rate(plan.dt);
        if i <= l.knot_lo.saturating_add(1) {
            let c = i - l.knot_lo;
            let [a, b] = [&l.knots[c], &l.knots[c + 1]];
            for k in 0..3 {
                let (a, b) = (&a[k][..n], &b[k][..n]);
                let (t, u) = (&mut l.track[k][..n], &mut l.track_u[k][..n]);
                for j in 0..n {
                    let d = b[j] - a[j];
                    t[j] = a[j] + d * f;
                    u[j] = d * rate;
                }
            }
        } else {
            for j in 0..n {
                let m = l.member[j] as usize;
                let (a, b) = (key.knot(i, m), key.knot(i + 1, m));
                set(&mut l.track, j, a + (b - a) * f);
                set(&mut l.track_u, j, (b - a) * rate);
            }
        }
    }
}

/// One step of the first `n` lanes of a velocity key: `v += (r s F + (V -
/// v)/(k dt)) dt`, the plan that reaches `V` in the `k` steps left, positions
/// free. Physics is off on the last step and contacts are skipped there, so
/// the velocity lands on `V` to rounding.
#[inline(always)]
fn velocity_lanes(
    env: &Env<'_>,
    key: &Key,
    l: &mut Lanes,
    n: usize,
    step: u64,
    track: Track,
    to: Vec3,
) {
    let dt = env.dt;
    let plan = Plan::new(key, step, dt);
    let measure = track != Track::Off;
    if measure {
        l.before = l.v;
    }
    let gain = 1.0 / (plan.left as f32 * dt);
    forces(env.field, l, n, plan.t);
    let r = &l.r[..n];
    for k in 0..3 {
        let (s, u) = (plan.s_axes[k], to[k]);
        let (p, v, a) = (&mut l.p[k][..n], &mut l.v[k][..n], &l.a[k][..n]);
        for j in 0..n {
            v[j] += (r[j] * s * a[j] + (u - v[j]) * gain) * dt;
            p[j] += v[j] * dt;
        }
    }
    if plan.left > 1 {
        collide(env.colliders, l, n, measure);
    }
    track_lanes(key, l, n, track);
}

/// One step of the first `n` lanes of a staggered key, lane by lane: each
/// member has its own end step (`Key::ends`), steers toward it with its own
/// plan and physics weight (the step kernel's formulas, per lane), and holds
/// on its destination after it.
#[allow(clippy::needless_range_loop)] // lanes are read and written by index
fn stagger_lanes(env: &Env<'_>, key: &Key, l: &mut Lanes, n: usize, step: u64, track: Track) {
    let dt = env.dt;
    let t = step as f32 * dt;
    for j in 0..n {
        let end = key.end_of(l.member[j] as usize);
        let (mut p, mut v, target) = (get(&l.p, j), get(&l.v, j), get(&l.target, j));
        if step >= end {
            match key.hold_mode {
                Hold::Pin => (p, v) = (target, Vec3::ZERO),
                Hold::Spring { stiffness, damping } => {
                    let a =
                        env.field.acceleration(p, v, t) + stiffness * (target - p) - damping * v;
                    v += a * dt;
                    p += v * dt;
                    for c in env.colliders {
                        c.resolve(&mut p, &mut v);
                    }
                }
            }
            set(&mut l.p, j, p);
            set(&mut l.v, j, v);
            continue;
        }
        let before = v;
        let plan = Plan::until(key, step, end, dt);
        let (left, s) = (plan.left, plan.s_axes[0]);
        let steer = match key.arrival_velocity {
            Some(va) if left > 1 => plan.soft(target, p, v, va),
            _ => plan.firm(target, p, v),
        };
        let mut touched = false;
        if left == 1 {
            v += steer * dt;
            p = if l.lands[j] { target } else { p + v * dt };
        } else {
            let f = env.field.acceleration(p, v, t);
            v += (l.r[j] * s * f + steer) * dt;
            p += v * dt;
            for c in env.colliders {
                touched |= c.resolve(&mut p, &mut v);
            }
        }
        set(&mut l.p, j, p);
        set(&mut l.v, j, v);
        let change = velocity_change(before, v);
        match track {
            Track::Off => {}
            Track::Path => {
                if let Some(x) = change {
                    l.dv[j] += x;
                    l.rated[j] += 1;
                }
                l.touched[j] |= touched as u32;
            }
            Track::Rating => {
                if let Some(x) = change {
                    l.rdv[j] += x as f64;
                }
                l.touched[j] |= touched as u32;
            }
        }
    }
}

#[inline(always)]
fn track_lanes(key: &Key, l: &mut Lanes, n: usize, track: Track) {
    match track {
        Track::Off => {}
        Track::Path => measure_lanes(key, l, n),
        Track::Rating => rate_lanes(key, l, n),
    }
}

/// Add one step to the rating sums of the first `n` lanes, as
/// `choose_path` does for one particle (f64 sums).
#[inline(always)]
fn rate_lanes(key: &Key, l: &mut Lanes, n: usize) {
    for j in 0..n {
        if let Some(x) = velocity_change(get(&l.before, j), get(&l.v, j)) {
            l.rdv[j] += x as f64;
        }
    }
    if key.morph.is_some() {
        for j in 0..n {
            l.rsq[j] += get(&l.p, j).distance_squared(get(&l.aim_now, j)) as f64;
        }
    }
}

/// Plausibility's choice for each member `m0 + j` of key `k` that `k`
/// controls (`None` for the others), `out.len() ≤ LANES`: every candidate
/// path of the block is simulated lane-wise by the solver's own step, so
/// the look-ahead follows the real path bit for bit. No heap allocation.
#[allow(clippy::too_many_arguments)]
#[allow(clippy::needless_range_loop)] // lane loops: kept as written (they vectorise)
pub(super) fn choose_block(
    ctx: &PathContext<'_>,
    key: &Key,
    k: u32,
    params: &Plausibility,
    m0: usize,
    control: &[Control],
    particles: &Particles,
    step: u64,
    len: u32,
    out: &mut [Option<Choice>],
) {
    SCRATCH.with_borrow_mut(|l| {
        let env = Env {
            dt: ctx.dt,
            field: ctx.field,
            colliders: ctx.colliders,
            keys: &[],
            life: None,
        };
        // Lanes hold the block's members that `k` controls, in order.
        let mut slot = [0u16; LANES];
        let mut n = 0;
        for (j, o) in out.iter_mut().enumerate() {
            *o = None;
            let m = m0 + j;
            let i = key.members[m] as usize;
            if control[i].key != k {
                continue;
            }
            slot[n] = j as u16;
            l.member[n] = m as u32;
            if !key.routed.is_empty() {
                l.routed[n] = key.routed[m];
            }
            set(&mut l.p0, n, particles.position[i]);
            set(&mut l.v0, n, particles.velocity[i]);
            set(&mut l.target, n, key.targets[m]);
            set(&mut l.aim, n, key.aim(m));
            let leaf = key.leaf_steer(m);
            if let Some(f) = leaf {
                set(&mut l.steer, n, f);
            }
            // A leaf's plan is only fresh at the step it was made: a
            // look-ahead that holds it does not land exactly.
            l.lands[n] = leaf.is_none() && key.snaps(m);
            l.draws[n] = Stream::new(
                ctx.seed,
                particles.id[i] as u64,
                step,
                rng::key(Purpose::Plausibility, key.index),
            );
            n += 1;
        }
        if n == 0 {
            return;
        }
        let leaf = key.density.as_ref().is_some_and(|d| d.grouped());
        let ln_accept = (params.accept as f64).ln();
        let ln_target = params.target.map_or(f64::INFINITY, |t| (t as f64).ln());
        let randomness = key.randomness.clamp(0.0, 1.0);
        let mut best = [Choice {
            r: 0.0,
            log_g: f64::NEG_INFINITY,
            attempts: 0,
            replaced: 0,
            rejections: 0,
        }; LANES];
        // Lanes whose search reached the target level: still stepped with the
        // others (lane-wise), no longer rated.
        let mut done = [false; LANES];
        for attempt in 0..params.attempts {
            if done[..n].iter().all(|&d| d) {
                break;
            }
            for j in 0..n {
                l.r[j] = 1.0 - randomness * l.draws[j].uniform();
            }
            l.p = l.p0;
            l.v = l.v0;
            l.knot_lo = usize::MAX;
            l.touched[..n].fill(0);
            l.rdv[..n].fill(0.0);
            l.rsq[..n].fill(0.0);
            for s in step..step + len as u64 {
                steer_lanes(&env, key, leaf, l, n, s, Track::Rating);
            }
            for j in 0..n {
                if done[j] {
                    continue;
                }
                let rating = Rating {
                    entered: l.touched[j] != 0,
                    dv: l.rdv[j],
                    sq: l.rsq[j],
                    steps: len,
                };
                let g = rating.log_g(params, get(&l.p, j), get(&l.aim, j));
                let b = &mut best[j];
                b.attempts += 1;
                b.rejections += rating.entered as u32;
                if attempt == 0 {
                    (b.r, b.log_g) = (l.r[j], g);
                } else if g - b.log_g > ln_accept {
                    (b.r, b.log_g) = (l.r[j], g);
                    b.replaced += 1;
                }
                done[j] = b.log_g >= ln_target;
            }
        }
        for j in 0..n {
            out[slot[j] as usize] = Some(best[j]);
        }
    })
}

/// Add one step to the path sums of the first `n` lanes (the lane-wise twin
/// of the solver's per-particle measurement).
#[inline(always)]
fn measure_lanes(key: &Key, l: &mut Lanes, n: usize) {
    let min2 = V_MIN * V_MIN;
    for j in 0..n {
        // `velocity_change` without its branch: unrated lanes add nothing.
        let (b, v) = (get(&l.before, j), get(&l.v, j));
        let vp2 = b.length_squared();
        let x = ((v - b).length_squared() / vp2).sqrt();
        let rated = vp2 >= min2;
        l.dv[j] += if rated { x } else { 0.0 };
        l.rated[j] += rated as u32;
    }
    if key.morph.is_some() {
        for k in 0..3 {
            let (p, q, sq) = (&l.p[k][..n], &l.aim_now[k][..n], &mut l.sq[..n]);
            for j in 0..n {
                sq[j] += (p[j] - q[j]) * (p[j] - q[j]);
            }
        }
    }
}

/// One step of the first `n` lanes holding after their key's end.
#[inline(always)]
fn hold_lanes(env: &Env<'_>, key: &Key, l: &mut Lanes, n: usize, step: u64) {
    let dt = env.dt;
    if let Some(track) = &key.motion {
        return ride_lanes(env, key, track, l, n, step);
    }
    match key.hold_mode {
        Hold::Pin => {
            for k in 0..3 {
                l.p[k][..n].copy_from_slice(&l.target[k][..n]);
                l.v[k][..n].fill(0.0);
            }
        }
        Hold::Spring { stiffness, damping } => {
            forces(env.field, l, n, step as f32 * dt);
            for k in 0..3 {
                let (p, v, a, t) = (
                    &l.p[k][..n],
                    &l.v[k][..n],
                    &mut l.a[k][..n],
                    &l.target[k][..n],
                );
                for j in 0..n {
                    a[j] = a[j] + stiffness * (t[j] - p[j]) - damping * v[j];
                }
            }
            euler(l, n, dt);
            collide(env.colliders, l, n, false);
        }
    }
}

/// One held step of the first `n` lanes of a key whose targets move: each
/// target is carried from where it was at the key's end to the step's end;
/// pinned members sit on it with its velocity, sprung ones are pulled to it.
fn ride_lanes(env: &Env<'_>, key: &Key, track: &PoseTrack, l: &mut Lanes, n: usize, step: u64) {
    let dt = env.dt;
    let end = track.at(key.end_step as f32 * dt);
    let (now, prev) = (track.at((step + 1) as f32 * dt), track.at(step as f32 * dt));
    let carried = |pose, target| track.place(pose, track.unplace(&end, target));
    match key.hold_mode {
        Hold::Pin => {
            for j in 0..n {
                let t = get(&l.target, j);
                let (q, q0) = (carried(&now, t), carried(&prev, t));
                set(&mut l.p, j, q);
                set(&mut l.v, j, (q - q0) / dt);
            }
        }
        Hold::Spring { stiffness, damping } => {
            forces(env.field, l, n, step as f32 * dt);
            for j in 0..n {
                let t = get(&l.target, j);
                let (q, q0) = (carried(&now, t), carried(&prev, t));
                let (p, v) = (get(&l.p, j), get(&l.v, j));
                // The spring and damper act on the position and velocity
                // relative to the moving anchor.
                let a = get(&l.a, j) + stiffness * (q - p) - damping * (v - (q - q0) / dt);
                set(&mut l.a, j, a);
            }
            euler(l, n, dt);
            collide(env.colliders, l, n, false);
        }
    }
}

/// One steered step of member `m` of `key` with physics weight `r`, one
/// particle at a time: the reference the lane kernel is tested against (it
/// computes the same bits), shared by the solver's step and plausibility's
/// look-ahead so that both follow the same path: `a = r·s·F + f`, colliders after; on the last step contacts are
/// skipped and the member is put on its target when `lands` (its plan, fresh
/// this step, ends there). `leaf` is the steering of a density leaf, else the
/// member's own arrival plan is used. Returns whether a collider was entered.
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
fn steered_step(
    ctx: &PathContext<'_>,
    key: &Key,
    m: usize,
    r: f32,
    leaf: Option<Vec3>,
    lands: bool,
    p: &mut Vec3,
    v: &mut Vec3,
    step: u64,
) -> bool {
    let dt = ctx.dt;
    let plan = Plan::new(key, step, dt);
    let target = key.targets[m];
    let steer = match (leaf, key.arrival_velocity) {
        (Some(f), _) => f,
        (None, _) if plan.tracks() => {
            let x = key.progress(step + plan.ahead - 1);
            let (t, u) = (key.temporary_target(m, x), key.temporary_velocity(m, x, dt));
            plan.soft(t, *p, *v, u)
        }
        // `soft_landing_acceleration` with its divisions hoisted.
        (None, Some(va)) if plan.left > 1 => plan.soft(target, *p, *v, va),
        (None, _) => plan.firm(target, *p, *v),
    };
    if plan.left == 1 {
        *v += steer * dt;
        if lands {
            // The plan lands on the target to float rounding; snap so
            // arrival is exact, and let arrival win over contact.
            debug_assert!(
                (*p + *v * dt - target).length()
                    <= 1e-4 * (1.0 + p.length() + target.length() + v.length() * dt),
                "the arrival plan missed: {} vs {target}",
                *p + *v * dt
            );
            *p = target;
        } else {
            *p += *v * dt;
        }
        return false;
    }
    let force = ctx.field.acceleration(*p, *v, plan.t);
    *v += (r * Vec3::from(plan.s_axes) * force + steer) * dt;
    *p += *v * dt;
    let mut touched = false;
    for c in ctx.colliders {
        touched |= c.resolve(p, v);
    }
    touched
}

#[cfg(test)]
mod tests {
    use super::super::{SimSpec, FREE};
    use super::*;
    use crate::colliders::ColliderShape;
    use crate::forces::Force;
    use crate::keyframe::{Assignment, PositionKeyframe, Scaling, Targets};
    use crate::time::{Timing, Window};
    use glam::Vec4;

    /// 700 particles: a keyframe over 0..400 (whole blocks), a soft-landing
    /// keyframe over every other particle of 400..700 (blocks of one), the
    /// rest free; a floor collider; steps run past the end into the hold.
    fn spec(forces: Vec<Force>, hold: Hold) -> SimSpec {
        let n = 700;
        let mut particles = Particles::with_capacity(n);
        for i in 0..n {
            let x = i as f32 * 0.618;
            let p = Vec3::new(x.sin(), 0.2 + (1.3 * x).cos().abs(), (0.7 * x).sin());
            particles.push(p, Vec3::new(0.3, -1.0, x.cos()), Vec4::ONE, 0.01, 0);
        }
        let points = |k: usize| -> Vec<Vec3> {
            (0..k)
                .map(|j| Vec3::new(j as f32 * 0.01 - 1.0, 0.5, 0.1))
                .collect()
        };
        let kf = |members: Vec<u32>, arrival: Option<Vec3>| PositionKeyframe {
            label: "k".into(),
            targets: Targets::Points {
                points: points(members.len()),
                colors: None,
                assignment: Assignment::InOrder,
            },
            members,
            window: Window {
                start: 0.0,
                end: 0.5,
                hold: 1.0,
            },
            hold_mode: hold,
            scaling: Scaling::Smooth,
            randomness: 0.7,
            arrival_velocity: arrival,
            ..PositionKeyframe::default()
        };
        let timing = Timing {
            fps: 24.0,
            substeps: 2,
            frames: 40,
        };
        SimSpec {
            forces,
            colliders: vec![Collider {
                shape: ColliderShape::Plane {
                    point: Vec3::ZERO,
                    normal: Vec3::Y,
                },
                bounce: 0.3,
                friction: 0.2,
                motion: None,
            }],
            position_keyframes: vec![
                kf((0..400).collect(), None),
                kf((400..700).step_by(2).collect(), Some(Vec3::Y)),
            ],
            ..SimSpec::new(3, timing, particles, vec!["g".into()])
        }
    }

    /// The scalar reference: what the solver did one particle at a time
    /// before the lane kernel, through `steered_step`.
    fn reference(sim: &Simulation, p: &mut [Vec3], v: &mut [Vec3], acc: &mut [PathAcc], step: u64) {
        let ctx = PathContext {
            seed: 0,
            dt: sim.dt,
            field: &sim.field,
            colliders: &sim.colliders,
        };
        let dt = sim.dt;
        for i in 0..p.len() {
            let (p, v) = (&mut p[i], &mut v[i]);
            let c = sim.control[i];
            if c.key == NONE {
                *v += sim.field.acceleration(*p, *v, step as f32 * dt) * dt;
                *p += *v * dt;
                for c in &sim.colliders {
                    c.resolve(p, v);
                }
                continue;
            }
            let key = &sim.keys[c.key as usize];
            let m = c.member as usize;
            if step >= key.end_step {
                match key.hold_mode {
                    Hold::Pin => (*p, *v) = (key.targets[m], Vec3::ZERO),
                    Hold::Spring { stiffness, damping } => {
                        let a = sim.field.acceleration(*p, *v, step as f32 * dt)
                            + stiffness * (key.targets[m] - *p)
                            - damping * *v;
                        *v += a * dt;
                        *p += *v * dt;
                        for c in &sim.colliders {
                            c.resolve(p, v);
                        }
                    }
                }
                continue;
            }
            let before = *v;
            let touched = steered_step(
                &ctx,
                key,
                m,
                key.r[m],
                key.leaf_steer(m),
                key.snaps(m),
                p,
                v,
                step,
            );
            let a = &mut acc[i];
            a.touched |= touched as u32;
            if let Some(x) = velocity_change(before, *v) {
                a.dv += x;
                a.rated += 1;
            }
        }
    }

    /// The scalar reference of [`choose_block`]: simulate `attempts` candidate
    /// paths of member `m` for `len` steps from `step`, one particle at a time.
    #[allow(clippy::too_many_arguments)]
    fn choose_path(
        ctx: &PathContext<'_>,
        key: &Key,
        params: &Plausibility,
        m: usize,
        id: u32,
        p0: Vec3,
        v0: Vec3,
        step: u64,
        len: u32,
    ) -> Choice {
        let mut draws = rng::Stream::new(
            ctx.seed,
            id as u64,
            step,
            rng::key(Purpose::Plausibility, key.index),
        );
        let aim = key.aim(m);
        let leaf = key.leaf_steer(m);
        // A leaf's plan is only fresh at the step it was made: a look-ahead that
        // holds it does not land exactly.
        let lands = leaf.is_none() && key.snaps(m);
        let ln_accept = (params.accept as f64).ln();
        let ln_target = params.target.map_or(f64::INFINITY, |t| (t as f64).ln());
        let mut best = Choice {
            r: key.r[m],
            log_g: f64::NEG_INFINITY,
            attempts: 0,
            replaced: 0,
            rejections: 0,
        };
        for attempt in 0..params.attempts {
            if best.log_g >= ln_target {
                break;
            }
            best.attempts += 1;
            let r = 1.0 - key.randomness.clamp(0.0, 1.0) * draws.uniform();
            let (mut p, mut v) = (p0, v0);
            let mut rating = Rating::default();
            for j in 0..len as u64 {
                let s = step + j;
                let before = v;
                let touched = steered_step(ctx, key, m, r, leaf, lands, &mut p, &mut v, s);
                rating.entered |= touched;
                rating.steps += 1;
                if let Some(x) = velocity_change(before, v) {
                    rating.dv += x as f64;
                }
                if !key.knots.is_empty() {
                    let q = key.temporary_target(m, key.progress(s));
                    rating.sq += p.distance_squared(q) as f64;
                }
            }
            let g = rating.log_g(params, p, aim);
            best.rejections += rating.entered as u32;
            if attempt == 0 {
                best.r = r;
                best.log_g = g;
            } else if g - best.log_g > ln_accept {
                best.r = r;
                best.log_g = g;
                best.replaced += 1;
            }
        }
        best
    }

    fn lanes_match_scalar(forces: Vec<Force>, hold: Hold) {
        let mut sim = Simulation::new(spec(forces, hold)).expect("valid spec");
        sim.measure_paths(true);
        let (mut p, mut v) = (
            sim.particles.position.clone(),
            sim.particles.velocity.clone(),
        );
        let mut acc = sim.acc.clone();
        let end = sim.keys[0].end_step;
        assert!(sim.control.iter().any(|c| c.key == NONE));
        // Uneven stretches, one ending on the last steered step, two in the hold.
        for (from, to) in [(0, 3), (3, end), (end, end + 1), (end + 1, end + 5)] {
            sim.integrate(from, to);
            for step in from..to {
                reference(&sim, &mut p, &mut v, &mut acc, step);
            }
        }
        let bits = |x: &[Vec3]| -> Vec<[u32; 3]> {
            x.iter()
                .map(|q| [q.x.to_bits(), q.y.to_bits(), q.z.to_bits()])
                .collect()
        };
        assert_eq!(bits(&sim.particles.position), bits(&p));
        assert_eq!(bits(&sim.particles.velocity), bits(&v));
        assert_eq!(sim.acc, acc);
        assert!(acc.iter().any(|a| a.rated > 0 && a.dv > 0.0));
        // Members of the first keyframe landed and are pinned or springing.
        let k0 = &sim.keys[0];
        assert!((p[7] - k0.targets[7]).length() < 0.5, "{}", p[7]);
        assert_ne!(sim.control[402].key, FREE.key);
    }

    #[test]
    fn lanes_match_scalar_steps_with_a_linear_field() {
        lanes_match_scalar(
            vec![
                Force::Gravity {
                    acceleration: Vec3::new(0.0, -9.81, 0.0),
                },
                Force::Drag {
                    linear: 0.5,
                    quadratic: 0.0,
                },
            ],
            Hold::Pin,
        );
    }

    #[test]
    fn lanes_match_scalar_steps_with_turbulence_and_quadratic_drag() {
        lanes_match_scalar(
            vec![
                Force::Gravity {
                    acceleration: Vec3::new(0.0, -9.81, 0.0),
                },
                Force::Drag {
                    linear: 0.2,
                    quadratic: 0.3,
                },
                Force::Turbulence {
                    amplitude: 3.0,
                    frequency: 1.5,
                    evolution: 0.5,
                    seed: 11,
                },
            ],
            Hold::Spring {
                stiffness: 20.0,
                damping: 2.0,
            },
        );
    }

    #[test]
    fn block_choices_match_one_particle_at_a_time() {
        let mut spec = spec(
            vec![
                Force::Gravity {
                    acceleration: Vec3::new(0.0, -9.81, 0.0),
                },
                Force::Turbulence {
                    amplitude: 4.0,
                    frequency: 1.0,
                    evolution: 0.3,
                    seed: 2,
                },
            ],
            Hold::Pin,
        );
        for (i, kf) in spec.position_keyframes.iter_mut().enumerate() {
            // The second keyframe stops a search at a middling rating.
            kf.plausibility = Some(Plausibility {
                attempts: 4,
                lookahead: 5,
                target: (i == 1).then_some(0.02),
                ..Plausibility::default()
            });
            kf.morph = Some(crate::region::Morph::new(|p: Vec3, w: f32| {
                p.length() - 1.0 + 0.2 * w
            }));
        }
        let sim = Simulation::new(spec).expect("valid spec");
        let ctx = PathContext {
            seed: sim.seed,
            dt: sim.dt,
            field: &sim.field,
            colliders: &sim.colliders,
        };
        let (mut compared, mut stopped_early) = (0, 0);
        for (k, key) in sim.keys.iter().enumerate() {
            let params = key.plausibility.expect("plausibility on");
            let mut out = vec![None; key.members.len()];
            for (b, chunk) in out.chunks_mut(LANES).enumerate() {
                choose_block(
                    &ctx,
                    key,
                    k as u32,
                    &params,
                    b * LANES,
                    &sim.control,
                    &sim.particles,
                    3,
                    5,
                    chunk,
                );
            }
            for (m, got) in out.iter().enumerate() {
                let i = key.members[m] as usize;
                let p = &sim.particles;
                let want = choose_path(
                    &ctx,
                    key,
                    &params,
                    m,
                    p.id[i],
                    p.position[i],
                    p.velocity[i],
                    3,
                    5,
                );
                let got = got.expect("the key controls its members");
                assert_eq!(got.r.to_bits(), want.r.to_bits(), "member {m}");
                assert_eq!(got.log_g.to_bits(), want.log_g.to_bits(), "member {m}");
                assert_eq!(
                    (got.attempts, got.replaced, got.rejections),
                    (want.attempts, want.replaced, want.rejections)
                );
                stopped_early += (got.attempts < params.attempts) as u32;
                compared += 1;
            }
        }
        assert_eq!(compared, 400 + 150);
        assert!(stopped_early > 0 && stopped_early < 150, "{stopped_early}");
    }
}
