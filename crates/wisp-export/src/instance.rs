//! [`InstanceMesh`]: the small mesh instanced on every particle (`output.instance`
//! in a scene): glb frames become `EXT_mesh_gpu_instancing` nodes over it, and
//! USD's point instancers use it as their prototype.

use glam::Vec3;

/// A triangle mesh drawn at every particle, rotated by its orientation and
/// scaled by `radius × scale`: modelled around the origin, in units of the
/// particle's radius (a mesh that fits the unit sphere has the particle's size).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstanceMesh {
    /// What the scene named (`quad` or the mesh file's name), for manifests
    /// and messages.
    pub name: String,
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<Vec3>,
    /// Triangles, three indices into `positions` each.
    pub indices: Vec<u32>,
    /// Instance size per metre of radius (`SCALE = radius × scale`).
    pub scale: f32,
}

impl InstanceMesh {
    /// The square `[-1, 1]²` in the XY plane, facing +Z (so `align: "normal"`
    /// lays it flat on a surface): a particle of radius r is a 2r × 2r card.
    pub fn quad(scale: f32) -> Self {
        Self {
            name: "quad".into(),
            positions: vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(-1.0, 1.0, 0.0),
            ],
            normals: vec![Vec3::Z; 4],
            indices: vec![0, 1, 2, 0, 2, 3],
            scale,
        }
    }

    /// A mesh from triangles (three corners each): vertices shared where
    /// corners are equal, normals the area-weighted average of the faces
    /// around each vertex (+Z where they cancel).
    pub fn from_triangles(name: &str, triangles: &[[Vec3; 3]], scale: f32) -> Self {
        let mut index = std::collections::HashMap::new();
        let mut positions = Vec::new();
        let mut indices = Vec::with_capacity(triangles.len() * 3);
        for t in triangles {
            for p in t {
                let key = p.to_array().map(f32::to_bits);
                let i = *index.entry(key).or_insert_with(|| {
                    positions.push(*p);
                    positions.len() as u32 - 1
                });
                indices.push(i);
            }
        }
        let mut normals = vec![Vec3::ZERO; positions.len()];
        for (t, k) in triangles.iter().zip(indices.chunks_exact(3)) {
            let n = (t[1] - t[0]).cross(t[2] - t[0]);
            for &i in k {
                normals[i as usize] += n;
            }
        }
        for n in &mut normals {
            *n = n.normalize_or(Vec3::Z);
        }
        Self {
            name: name.into(),
            positions,
            normals,
            indices,
            scale,
        }
    }

    /// The box around the positions.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_corners_and_face_normals() {
        let q = InstanceMesh::quad(1.0);
        let tris: Vec<[Vec3; 3]> = q
            .indices
            .chunks_exact(3)
            .map(|k| {
                k.iter()
                    .map(|&i| q.positions[i as usize])
                    .collect::<Vec<_>>()
            })
            .map(|v| [v[0], v[1], v[2]])
            .collect();
        let m = InstanceMesh::from_triangles("card", &tris, 2.0);
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.indices, q.indices);
        assert!(m.normals.iter().all(|&n| n == Vec3::Z));
        assert_eq!(
            m.bounds(),
            (Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0))
        );
    }
}
