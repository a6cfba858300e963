//! Colour, alpha and radius: attribute keyframes ([`AttributeKey`]) and the
//! colours position keyframes blend toward, applied at frame times.

use super::keys::check_members;
use super::{SimError, Simulation};
use crate::keyframe::{AttributeKeyframe, AttributeTarget, Scaling};
use crate::particles::Particles;
use crate::rng::{self, Purpose};
use crate::time::Window;
use glam::Vec4;

/// An attribute keyframe, checked, with its per-member delays.
#[derive(Debug)]
pub(super) struct AttributeKey {
    pub(super) members: Vec<u32>,
    target: AttributeTarget,
    start: f32,
    end: f32,
    scaling: Scaling,
    /// Per member start of its own window (start + delay).
    member_start: Vec<f32>,
    /// Per member value captured when the keyframe began (RGBA or radius in x).
    pub(super) from: Vec<Vec4>,
    pub(super) captured: bool,
}

/// Every attribute key of a spec, checked, in spec order.
pub(super) fn build(
    seed: u64,
    particles: &Particles,
    keyframes: Vec<AttributeKeyframe>,
) -> Result<Vec<AttributeKey>, SimError> {
    keyframes
        .into_iter()
        .enumerate()
        .map(|(index, kf)| AttributeKey::new(seed, particles, index as u32, kf))
        .collect()
}

impl AttributeKey {
    /// The key of attribute keyframe number `index`, checked.
    fn new(
        seed: u64,
        particles: &Particles,
        index: u32,
        kf: AttributeKeyframe,
    ) -> Result<AttributeKey, SimError> {
        let bad = |message: String| SimError::keyframe(&kf.label, message);
        Window::span(kf.start, kf.end)
            .check_span()
            .map_err(|e| bad(e.to_string()))?;
        if let AttributeTarget::RgbaPerMember(v) = &kf.target {
            if v.len() != kf.members.len() {
                return Err(bad(format!(
                    "{} colours for {} particles",
                    v.len(),
                    kf.members.len()
                )));
            }
        }
        check_members(&kf.label, &kf.members, particles.len())?;
        let span = kf.end - kf.start;
        let member_start = kf
            .members
            .iter()
            .map(|&m| {
                let u = rng::Stream::new(
                    seed,
                    particles.id[m as usize] as u64,
                    0,
                    rng::key(Purpose::AttributeDelay, index),
                )
                .uniform();
                kf.start + kf.randomness.clamp(0.0, 1.0) * u * span
            })
            .collect();
        Ok(AttributeKey {
            from: Vec::new(),
            captured: false,
            member_start,
            members: kf.members,
            target: kf.target,
            start: kf.start,
            end: kf.end,
            scaling: kf.scaling,
        })
    }

    /// Set the members' attribute for time `t`, capturing the values to
    /// blend from when the keyframe begins.
    fn apply(&mut self, t: f32, p: &mut Particles) {
        if t < self.start {
            return;
        }
        if !self.captured {
            self.from = self
                .members
                .iter()
                .map(|&i| match self.target {
                    AttributeTarget::Radius(_) => Vec4::splat(p.radius[i as usize]),
                    _ => p.color[i as usize],
                })
                .collect();
            self.captured = true;
        }
        for (m, &i) in self.members.iter().enumerate() {
            let s = self.member_start[m];
            let x = if self.end > s {
                (t - s) / (self.end - s)
            } else {
                1.0
            };
            let w = if t >= self.end {
                1.0
            } else {
                self.scaling.ease(x)
            };
            let from = self.from[m];
            let i = i as usize;
            match &self.target {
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

impl Simulation {
    /// Set colours, alpha and radius for the current frame time: the
    /// colours of position keyframes with coloured targets first, then the
    /// attribute keyframes in spec order.
    pub(super) fn apply_attributes(&mut self) {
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
            key.apply(t, p);
        }
    }
}
