//! Forces `F_i` of the paper: everything physical that acts on a particle.
//! Particles have unit mass, so forces are accelerations (m/s²).

use glam::Vec3;

/// One force of the scene.
#[derive(Debug, Clone, PartialEq)]
pub enum Force {
    /// Constant acceleration, e.g. (0, -9.81, 0).
    Gravity {
        /// m/s².
        acceleration: Vec3,
    },
    /// Constant lift of hot smoke; a separate entry so artists can key it apart from gravity.
    Buoyancy {
        /// m/s².
        acceleration: Vec3,
    },
    /// Air resistance: `-linear·v - quadratic·|v|·v`.
    Drag {
        /// 1/s.
        linear: f32,
        /// 1/m.
        quadratic: f32,
    },
    /// Pulls velocity toward the wind's: `strength·(velocity - v)`.
    Wind {
        /// m/s.
        velocity: Vec3,
        /// 1/s.
        strength: f32,
    },
    /// Curl-noise turbulence: `amplitude·curl(N(frequency·p, evolution·t))`.
    Turbulence {
        /// m/s².
        amplitude: f32,
        /// 1/m: spatial frequency of the noise.
        frequency: f32,
        /// 1/s: how fast the field changes (0 = frozen).
        evolution: f32,
        /// Selects the noise field; derived from the scene seed unless set.
        seed: u32,
    },
    /// Swirl around an axis: tangential acceleration `strength / (1 + d)^falloff`,
    /// d the distance to the axis.
    Vortex {
        /// A point on the axis, m.
        center: Vec3,
        /// Axis direction (normalised when compiled); right-handed swirl.
        axis: Vec3,
        /// m/s².
        strength: f32,
        /// Dimensionless exponent; 0 = no falloff.
        falloff: f32,
    },
    /// Pull toward (negative strength: push from) a point:
    /// `strength / (1 + d)^falloff` along the direction to the centre.
    Attractor {
        /// m.
        center: Vec3,
        /// m/s².
        strength: f32,
        /// Dimensionless exponent; 0 = no falloff.
        falloff: f32,
    },
}

/// Noise lattice coordinates the noise can take: the noise finds its
/// simplex with a float rounding trick exact below 2^22 in magnitude (after
/// a skew that can double a coordinate), and a fractional part of 1e9 would
/// overflow its kernel to inf (NaN accelerations, even at amplitude 0). So
/// coordinates are wrapped by the period 2^20 (a million lattice cells,
/// a thousand km at usual frequencies), which changes nothing below it (bit
/// for bit) and keeps every input finite (a product that overflowed to inf
/// maps to 0).
#[inline(always)]
fn noise_domain(q: Vec3) -> Vec3 {
    Vec3::new(
        noise_coordinate(q.x),
        noise_coordinate(q.y),
        noise_coordinate(q.z),
    )
}

/// Period of [`noise_domain`]'s wrap: 2^20 lattice units.
const NOISE_PERIOD: f32 = 1_048_576.0;

/// One coordinate of [`noise_domain`].
#[inline(always)]
fn noise_coordinate(x: f32) -> f32 {
    if x.abs() < NOISE_PERIOD {
        x
    } else if x.is_finite() {
        x.rem_euclid(NOISE_PERIOD)
    } else {
        // Position × frequency overflowed f32: any lattice point will do.
        0.0
    }
}

/// Particles whose turbulence is evaluated together: 8 f32 fill an AVX2
/// register.
const NOISE_LANES: usize = 8;

/// The scene's forces folded into the cheapest form to evaluate per
/// particle: constants summed, drag and wind merged into linear terms.
#[derive(Debug, Clone, Default)]
pub struct ForceField {
    constant: Vec3,
    linear: f32,
    quadratic: f32,
    /// The most drag (1/s) one step can take: `1/dt`. Stronger drag would
    /// reverse the velocity within the step and grow without bound.
    max_drag: f32,
    turbulence: Vec<(f32, f32, f32, u32)>,
    vortices: Vec<(Vec3, Vec3, f32, f32)>,
    attractors: Vec<(Vec3, f32, f32)>,
}

impl ForceField {
    /// Fold a list of forces.
    pub fn new(forces: &[Force]) -> Self {
        let mut f = ForceField {
            max_drag: f32::INFINITY,
            ..ForceField::default()
        };
        for force in forces {
            match *force {
                Force::Gravity { acceleration } | Force::Buoyancy { acceleration } => {
                    f.constant += acceleration
                }
                Force::Drag { linear, quadratic } => {
                    f.linear += linear;
                    f.quadratic += quadratic;
                }
                Force::Wind { velocity, strength } => {
                    f.constant += strength * velocity;
                    f.linear += strength;
                }
                Force::Turbulence {
                    amplitude,
                    frequency,
                    evolution,
                    seed,
                } => f.turbulence.push((amplitude, frequency, evolution, seed)),
                Force::Vortex {
                    center,
                    axis,
                    strength,
                    falloff,
                } => f
                    .vortices
                    .push((center, axis.normalize_or_zero(), strength, falloff)),
                Force::Attractor {
                    center,
                    strength,
                    falloff,
                } => f.attractors.push((center, strength, falloff)),
            }
        }
        f
    }

    /// Cap the drag for steps of `dt`: where linear plus quadratic drag
    /// would exceed `1/dt` — it would reverse the velocity within one step,
    /// and then grow without bound, as after a fast arrival under strong
    /// quadratic drag — it is `1/dt`, which stops the particle instead.
    /// Below the cap nothing changes, bit for bit. (Linear drag alone above
    /// it is refused by scene validation.)
    pub fn limit_drag_to_step(mut self, dt: f32) -> Self {
        if dt > 0.0 {
            self.max_drag = 1.0 / dt;
        }
        self
    }

    /// Total acceleration on a particle at `p` with velocity `v` at time `t`.
    // Always inlined: it sits in the innermost loop of every step kernel.
    #[inline(always)]
    pub fn acceleration(&self, p: Vec3, v: Vec3, t: f32) -> Vec3 {
        let mut a = self.constant - self.linear * v;
        if self.quadratic != 0.0 {
            let k = self.quadratic * v.length();
            if self.linear + k > self.max_drag {
                a = self.constant - self.max_drag * v;
            } else {
                a -= k * v;
            }
        }
        if self.has_fields() {
            self.add_fields(&mut a, p, t);
        }
        a
    }

    /// True when turbulence, vortices or attractors act: the terms that
    /// depend on position (turbulence is added lane-wise, vortices and
    /// attractors one particle at a time).
    #[inline]
    pub fn has_fields(&self) -> bool {
        !(self.turbulence.is_empty() && self.vortices.is_empty() && self.attractors.is_empty())
    }

    /// `(c, l)` when the field is `c - l·v` alone (no quadratic drag, no
    /// position-dependent terms): step kernels then fold it into their own
    /// loops, with the same bits as [`ForceField::acceleration`].
    #[inline]
    pub fn linear_only(&self) -> Option<(Vec3, f32)> {
        (self.quadratic == 0.0 && !self.has_fields()).then_some((self.constant, self.linear))
    }

    /// Add the position-dependent terms, in the order `acceleration` sums them.
    #[inline(always)]
    fn add_fields(&self, a: &mut Vec3, p: Vec3, t: f32) {
        for &(amplitude, frequency, evolution, seed) in &self.turbulence {
            let q = noise_domain(p * frequency);
            *a += amplitude * crate::noise::animated_curl(q, t * evolution, seed);
        }
        self.add_point_fields(a, p);
    }

    /// Add vortices and attractors.
    #[inline(always)]
    fn add_point_fields(&self, a: &mut Vec3, p: Vec3) {
        for &(center, axis, strength, falloff) in &self.vortices {
            let r = p - center;
            let radial = r - r.dot(axis) * axis;
            let d = radial.length();
            if d > 1e-6 {
                let tangent = axis.cross(radial) / d;
                *a += tangent * (strength * (1.0 + d).powf(-falloff));
            }
        }
        for &(center, strength, falloff) in &self.attractors {
            let r = center - p;
            let d = r.length();
            if d > 1e-6 {
                *a += r / d * (strength * (1.0 + d).powf(-falloff));
            }
        }
    }

    /// [`ForceField::acceleration`] of a block of particles held as separate
    /// x, y, z arrays (`p[axis][j]`), into `a`, bit for bit the same. The
    /// velocity terms run as loops the compiler vectorises; position-dependent
    /// fields are added per particle. All slices must have the same length.
    #[inline]
    pub fn acceleration_lanes(&self, p: [&[f32]; 3], v: [&[f32]; 3], t: f32, a: [&mut [f32]; 3]) {
        let [ax, ay, az] = a;
        let n = ax.len();
        let (vx, vy, vz) = (&v[0][..n], &v[1][..n], &v[2][..n]);
        let (ay, az) = (&mut ay[..n], &mut az[..n]);
        let (c, l, q, m) = (self.constant, self.linear, self.quadratic, self.max_drag);
        for j in 0..n {
            ax[j] = c.x - l * vx[j];
            ay[j] = c.y - l * vy[j];
            az[j] = c.z - l * vz[j];
        }
        if q != 0.0 {
            for j in 0..n {
                // `v.length()` as glam computes it: (x² + y²) + z².
                let qs = q * (vx[j] * vx[j] + vy[j] * vy[j] + vz[j] * vz[j]).sqrt();
                if l + qs > m {
                    ax[j] = c.x - m * vx[j];
                    ay[j] = c.y - m * vy[j];
                    az[j] = c.z - m * vz[j];
                } else {
                    ax[j] -= qs * vx[j];
                    ay[j] -= qs * vy[j];
                    az[j] -= qs * vz[j];
                }
            }
        }
        let p = [&p[0][..n], &p[1][..n], &p[2][..n]];
        if !self.turbulence.is_empty() {
            self.add_turbulence_lanes(p, [ax, ay, az], t);
        }
        if !(self.vortices.is_empty() && self.attractors.is_empty()) {
            for j in 0..n {
                let mut acc = Vec3::new(ax[j], ay[j], az[j]);
                self.add_point_fields(&mut acc, Vec3::new(p[0][j], p[1][j], p[2][j]));
                (ax[j], ay[j], az[j]) = (acc.x, acc.y, acc.z);
            }
        }
    }

    /// Add every turbulence term for a block of particles, [`NOISE_LANES`]
    /// at a time, with AVX2 where the CPU has it. The same bits either way:
    /// the vector code runs the scalar code's IEEE operations lane by lane,
    /// and Rust never fuses a multiply and an add.
    // The crate's one unsafe block: calling the AVX2 build after checking
    // the CPU has it.
    #[allow(unsafe_code)]
    fn add_turbulence_lanes(&self, p: [&[f32]; 3], a: [&mut [f32]; 3], t: f32) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                return unsafe { self.add_turbulence_avx2(p, a, t) };
            }
        }
        self.add_turbulence_portable(p, a, t);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn add_turbulence_avx2(&self, p: [&[f32]; 3], a: [&mut [f32]; 3], t: f32) {
        self.add_turbulence_portable(p, a, t);
    }

    #[inline(always)]
    fn add_turbulence_portable(&self, p: [&[f32]; 3], mut a: [&mut [f32]; 3], t: f32) {
        const W: usize = NOISE_LANES;
        let n = a[0].len();
        for &(amplitude, frequency, evolution, seed) in &self.turbulence {
            let tau = t * evolution;
            for start in (0..n).step_by(W) {
                let m = W.min(n - start);
                let mut q = [[0.0f32; W]; 3];
                for (qk, pk) in q.iter_mut().zip(p) {
                    for (qj, &pj) in qk.iter_mut().zip(&pk[start..start + m]) {
                        *qj = pj * frequency;
                    }
                    // Branch free, so it vectorises: almost never taken.
                    let inside = qk.iter().fold(true, |ok, x| ok & (x.abs() < NOISE_PERIOD));
                    if !inside {
                        qk.iter_mut().for_each(|x| *x = noise_coordinate(*x));
                    }
                }
                let c = crate::noise::animated_curl_lanes(q, tau, seed);
                for (ak, ck) in a.iter_mut().zip(&c) {
                    for (aj, &cj) in ak[start..start + m].iter_mut().zip(ck) {
                        *aj += amplitude * cj;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wind_pulls_velocity_toward_wind() {
        let f = ForceField::new(&[Force::Wind {
            velocity: Vec3::X,
            strength: 2.0,
        }]);
        assert_eq!(
            f.acceleration(Vec3::ZERO, Vec3::ZERO, 0.0),
            Vec3::new(2.0, 0.0, 0.0)
        );
        assert_eq!(f.acceleration(Vec3::ZERO, Vec3::X, 0.0), Vec3::ZERO);
    }

    #[test]
    fn vortex_is_tangential_and_attractor_radial() {
        let f = ForceField::new(&[Force::Vortex {
            center: Vec3::ZERO,
            axis: Vec3::Y,
            strength: 1.0,
            falloff: 0.0,
        }]);
        let a = f.acceleration(Vec3::X, Vec3::ZERO, 0.0);
        assert!((a - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6, "{a}");
        let g = ForceField::new(&[Force::Attractor {
            center: Vec3::ZERO,
            strength: 3.0,
            falloff: 1.0,
        }]);
        let a = g.acceleration(Vec3::new(0.0, 2.0, 0.0), Vec3::ZERO, 0.0);
        assert!((a - Vec3::new(0.0, -1.0, 0.0)).length() < 1e-6, "{a}");
    }

    #[test]
    fn lanes_match_one_at_a_time_bit_for_bit() {
        let f = ForceField::new(&[
            Force::Gravity {
                acceleration: Vec3::new(0.0, -9.81, 0.0),
            },
            Force::Drag {
                linear: 0.5,
                quadratic: 0.2,
            },
            Force::Wind {
                velocity: Vec3::new(0.3, 0.0, 0.1),
                strength: 1.5,
            },
            Force::Turbulence {
                amplitude: 2.0,
                frequency: 1.3,
                evolution: 0.4,
                seed: 7,
            },
            Force::Vortex {
                center: Vec3::ZERO,
                axis: Vec3::Y,
                strength: 1.0,
                falloff: 1.5,
            },
            Force::Attractor {
                center: Vec3::ONE,
                strength: -2.0,
                falloff: 1.0,
            },
        ]);
        let n = 37;
        let point = |j: usize, s: f32| {
            let x = j as f32 * s;
            Vec3::new(x.sin(), (1.7 * x).cos(), 0.3 * x - 2.0)
        };
        let p: Vec<Vec3> = (0..n).map(|j| point(j, 0.37)).collect();
        let v: Vec<Vec3> = (0..n).map(|j| 3.0 * point(j, 1.1)).collect();
        let split =
            |x: &[Vec3]| -> [Vec<f32>; 3] { [0, 1, 2].map(|k| x.iter().map(|q| q[k]).collect()) };
        let (ps, vs) = (split(&p), split(&v));
        let mut a = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let [ax, ay, az] = &mut a;
        f.acceleration_lanes(
            [&ps[0], &ps[1], &ps[2]],
            [&vs[0], &vs[1], &vs[2]],
            0.8,
            [ax, ay, az],
        );
        for j in 0..n {
            let one = f.acceleration(p[j], v[j], 0.8);
            for k in 0..3 {
                assert_eq!(a[k][j].to_bits(), one[k].to_bits(), "particle {j} axis {k}");
            }
            assert!(one.length() > 0.0);
        }
    }
}

#[cfg(test)]
mod noise_domain_tests {
    use super::*;

    /// The AVX2 build (taken on this machine when the CPU has it) and the
    /// baseline build give the same bits: caches do not depend on the CPU.
    #[test]
    fn avx2_and_baseline_turbulence_agree_bit_for_bit() {
        let field = ForceField::new(&[
            Force::Turbulence {
                amplitude: 3.0,
                frequency: 1.7,
                evolution: 0.6,
                seed: 11,
            },
            Force::Turbulence {
                amplitude: 0.5,
                frequency: 9.0,
                evolution: 0.0,
                seed: 2,
            },
        ]);
        let n = 61;
        let p: [Vec<f32>; 3] = [0.37f32, -1.3, 0.71].map(|s| {
            (0..n)
                .map(|j| (j as f32 * s).sin() * 40.0 + if j == 7 { 3e9 } else { 0.0 })
                .collect()
        });
        let p = [p[0].as_slice(), p[1].as_slice(), p[2].as_slice()];
        for t in [0.0, 0.4, 2.9] {
            let mut fast = [vec![0.5f32; n], vec![-1.0; n], vec![0.0; n]];
            let mut base = fast.clone();
            let [a, b, c] = &mut fast;
            field.add_turbulence_lanes(p, [a, b, c], t);
            let [a, b, c] = &mut base;
            field.add_turbulence_portable(p, [a, b, c], t);
            for k in 0..3 {
                for j in 0..n {
                    assert_eq!(fast[k][j].to_bits(), base[k][j].to_bits(), "{t} {k} {j}");
                }
            }
        }
    }

    /// Turbulence stays finite however far out a particle is (the
    /// numerical-safety property test found NaN at 4.4e8 m with frequency 4.8).
    #[test]
    fn turbulence_is_finite_far_from_the_origin() {
        let field = ForceField::new(&[Force::Turbulence {
            amplitude: 1.0,
            frequency: 4.835914,
            evolution: 0.5,
            seed: 3,
        }]);
        for x in [0.0, 1e3, 3.4e6, 4.4e8, -2e9, 1e20, -3e38] {
            let a = field.acceleration(Vec3::new(x, -x, 0.5 * x), Vec3::ZERO, 1.0);
            assert!(a.is_finite(), "{a} at {x}");
        }
        // Unchanged below 2^20 lattice units.
        let q = Vec3::new(-1_048_575.5, 123.25, -0.5);
        assert_eq!(noise_domain(q), q);
    }
}
