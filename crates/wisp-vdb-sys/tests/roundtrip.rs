//! Points and density files written through the shim, read back through the
//! shim and through an independent reader (Debian's pyopenvdb).

#![allow(clippy::unwrap_used)] // tests: a panic is the failure report

use std::path::Path;

use wisp_vdb_sys::testing::pyopenvdb;
use wisp_vdb_sys::{
    read_density, read_points, write_density, write_points, DensityVoxels, GridClass,
    PointAttributes, PointsOptions, VdbError, DENSITY_GRID,
};

/// Deterministic pseudo-random floats in [0, 1) (splitmix64), so the test
/// data is the same on every run without a rand dependency.
fn unit(seed: u64) -> f32 {
    let mut z = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
}

struct Cloud {
    position: Vec<[f32; 3]>,
    velocity: Vec<[f32; 3]>,
    color: Vec<[f32; 3]>,
    alpha: Vec<f32>,
    pscale: Vec<f32>,
    id: Vec<i32>,
    age: Vec<f32>,
    orient: Vec<[f32; 4]>,
}

/// A unit quaternion x y z w from four draws (every sign, real part anywhere).
fn quat(r: impl Fn(u64) -> f32) -> [f32; 4] {
    let q = [r(12) - 0.5, r(13) - 0.5, r(14) - 0.5, r(15) - 0.5];
    let n = q.iter().map(|c| c * c).sum::<f32>().sqrt().max(1e-6);
    q.map(|c| c / n)
}

fn cloud(n: usize) -> Cloud {
    let r = |i: usize, k: u64| unit(i as u64 * 16 + k);
    Cloud {
        // Spread over a few metres, away from the origin, negative and positive.
        position: (0..n)
            .map(|i| [r(i, 0) * 4.0 - 1.0, r(i, 1) * 2.0 + 3.0, r(i, 2) * -5.0])
            .collect(),
        velocity: (0..n)
            .map(|i| [r(i, 3) - 0.5, r(i, 4) * 9.0, -r(i, 5)])
            .collect(),
        color: (0..n).map(|i| [r(i, 6), r(i, 7), r(i, 8)]).collect(),
        alpha: (0..n).map(|i| r(i, 9)).collect(),
        pscale: (0..n).map(|i| 0.001 + r(i, 10) * 0.01).collect(),
        // Ids not in index order, to prove the attributes travel together.
        id: (0..n).map(|i| ((i * 7919) % n) as i32).collect(),
        age: (0..n).map(|i| r(i, 11) * 10.0).collect(),
        orient: (0..n).map(|i| quat(|k| r(i, k))).collect(),
    }
}

fn attrs(c: &Cloud) -> PointAttributes<'_> {
    PointAttributes {
        position: &c.position,
        velocity: Some(&c.velocity),
        color: Some(&c.color),
        alpha: Some(&c.alpha),
        pscale: Some(&c.pscale),
        id: Some(&c.id),
        age: Some(&c.age),
        orient: Some(&c.orient),
    }
}

#[test]
fn points_round_trip_count_and_every_attribute() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("points_0001.vdb");
    let n = 5000;
    let c = cloud(n);
    write_points(&path, &attrs(&c), &PointsOptions::default()).unwrap();

    let back = read_points(&path, Some("points")).unwrap();
    assert_eq!(back.len(), n);
    assert!(back.voxel_size > 0.0);
    let id = back.id.as_ref().expect("id read back");
    // Written index of each read point, through its id.
    let mut written_of_id = vec![usize::MAX; n];
    for (i, &id) in c.id.iter().enumerate() {
        written_of_id[id as usize] = i;
    }
    let mut seen = vec![false; n];
    let mut max_pos_err = 0.0f32;
    for (k, &pid) in id.iter().enumerate() {
        let i = written_of_id[pid as usize];
        assert!(!seen[i], "id {pid} read twice");
        seen[i] = true;
        for a in 0..3 {
            max_pos_err = max_pos_err.max((back.position[k][a] - c.position[i][a]).abs());
        }
        assert_eq!(back.velocity.as_ref().unwrap()[k], c.velocity[i]);
        assert_eq!(back.color.as_ref().unwrap()[k], c.color[i]);
        assert_eq!(back.alpha.as_ref().unwrap()[k], c.alpha[i]);
        assert_eq!(back.pscale.as_ref().unwrap()[k], c.pscale[i]);
        assert_eq!(back.age.as_ref().unwrap()[k], c.age[i]);
        // Houdini's order, x y z w, bit for bit (no codec).
        assert_eq!(back.orient.as_ref().unwrap()[k], c.orient[i]);
    }
    assert!(seen.iter().all(|&s| s));
    // P is stored relative to its voxel centre in float: the round trip is
    // exact to a few ulps of the coordinates' magnitude (|x| < 6 m here).
    assert!(max_pos_err <= 2e-6, "max position error {max_pos_err} m");
}

#[test]
fn absent_attributes_read_back_as_none() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.vdb");
    let c = cloud(100);
    let only_p = PointAttributes {
        position: &c.position,
        pscale: Some(&c.pscale),
        ..Default::default()
    };
    write_points(
        &path,
        &only_p,
        &PointsOptions {
            voxel_size: Some(0.5),
            ..Default::default()
        },
    )
    .unwrap();
    let back = read_points(&path, None).unwrap();
    assert_eq!(back.len(), 100);
    assert_eq!(back.voxel_size, 0.5);
    assert!(back.velocity.is_none() && back.color.is_none() && back.id.is_none());
    assert!(back.orient.is_none());
    let mut got = back.pscale.unwrap();
    let mut want = c.pscale.clone();
    got.sort_by(f32::total_cmp);
    want.sort_by(f32::total_cmp);
    assert_eq!(got, want);
}

#[test]
fn empty_point_set_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.vdb");
    write_points(
        &path,
        &PointAttributes::default(),
        &PointsOptions::default(),
    )
    .unwrap();
    let back = read_points(&path, Some("points")).unwrap();
    assert!(back.is_empty());
}

#[test]
fn same_points_give_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.vdb"), dir.path().join("b.vdb"));
    let c = cloud(3000);
    write_points(&a, &attrs(&c), &PointsOptions::default()).unwrap();
    write_points(&b, &attrs(&c), &PointsOptions::default()).unwrap();
    let (ba, bb) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_eq!(ba, bb, "OpenVDB's random UUID must have been replaced");
    let c2 = cloud(3001);
    write_points(&b, &attrs(&c2), &PointsOptions::default()).unwrap();
    let bb = std::fs::read(&b).unwrap();
    assert_ne!(ba[21..57], bb[21..57], "different contents, different UUID");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.vdb");
    let c = cloud(10);
    let short = PointAttributes {
        position: &c.position,
        age: Some(&c.age[..9]),
        ..Default::default()
    };
    let e = write_points(&path, &short, &PointsOptions::default()).unwrap_err();
    assert!(matches!(e, VdbError::InvalidInput { .. }), "{e}");
    assert!(e.to_string().contains("age"), "{e}");
    let short = PointAttributes {
        position: &c.position,
        orient: Some(&c.orient[..9]),
        ..Default::default()
    };
    let e = write_points(&path, &short, &PointsOptions::default()).unwrap_err();
    assert!(e.to_string().contains("orient"), "{e}");

    let mut nan = c.position.clone();
    nan[3][1] = f32::NAN;
    let e = write_points(
        &path,
        &PointAttributes {
            position: &nan,
            ..Default::default()
        },
        &PointsOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("point 3"), "{e}");

    let e = write_points(
        &path,
        &attrs(&c),
        &PointsOptions {
            voxel_size: Some(-1.0),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, VdbError::InvalidInput { .. }), "{e}");
    assert!(!path.exists(), "nothing written on invalid input");
}

#[test]
fn unwritable_or_missing_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain_file");
    std::fs::write(&file, b"not a folder").unwrap();
    let c = cloud(10);
    // A path under a regular file cannot be created, even by root.
    let inside = file.join("points_0001.vdb");
    let e = write_points(&inside, &attrs(&c), &PointsOptions::default()).unwrap_err();
    assert!(matches!(e, VdbError::Io { .. }), "{e}");
    assert!(e.to_string().contains("plain_file"), "{e}");
    let voxels = DensityVoxels {
        voxel_size: 0.1,
        ijk: &[[0, 0, 0]],
        values: &[1.0],
    };
    let e = write_density(&inside, DENSITY_GRID, &voxels).unwrap_err();
    assert!(matches!(e, VdbError::Io { .. }), "{e}");

    let e = read_points(&dir.path().join("missing.vdb"), None).unwrap_err();
    assert!(matches!(e, VdbError::Io { .. }), "{e}");
    let e = read_points(&file, None).unwrap_err();
    assert!(
        matches!(e, VdbError::Io { .. } | VdbError::OpenVdb { .. }),
        "{e}"
    );
}

#[test]
fn wrong_grid_type_or_name_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let dens = dir.path().join("density_0001.vdb");
    let voxels = DensityVoxels {
        voxel_size: 0.1,
        ijk: &[[0, 0, 0]],
        values: &[1.0],
    };
    write_density(&dens, DENSITY_GRID, &voxels).unwrap();
    let e = read_points(&dens, None).unwrap_err();
    assert!(matches!(e, VdbError::OpenVdb { .. }), "{e}");
    let e = read_points(&dens, Some("density")).unwrap_err();
    assert!(e.to_string().contains("not a"), "{e}");
    let e = read_density(&dens, Some("smoke")).unwrap_err();
    assert!(e.to_string().contains("smoke"), "{e}");
}

/// A small blob of voxels with known values.
fn blob() -> (Vec<[i32; 3]>, Vec<f32>) {
    let mut ijk = Vec::new();
    let mut val = Vec::new();
    for k in -3i32..5 {
        for j in 10..14 {
            for i in -20..-12 {
                ijk.push([i, j, k]);
                val.push(0.25 + (i + j + k).rem_euclid(7) as f32 * 0.5);
            }
        }
    }
    (ijk, val)
}

/// Writes [`blob`] to `path` (voxel size 0.05) and returns it.
fn write_blob(path: &Path) -> (Vec<[i32; 3]>, Vec<f32>) {
    let (ijk, val) = blob();
    let voxels = DensityVoxels {
        voxel_size: 0.05,
        ijk: &ijk,
        values: &val,
    };
    write_density(path, DENSITY_GRID, &voxels).unwrap();
    (ijk, val)
}

#[test]
fn density_round_trips_through_the_shim() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("density_0001.vdb");
    let (ijk, val) = write_blob(&path);
    let back = read_density(&path, Some(DENSITY_GRID)).unwrap();
    assert_eq!(back.class, GridClass::FogVolume);
    assert_eq!(back.voxel_size, 0.05);
    let mut got: Vec<([i32; 3], f32)> = back.ijk.into_iter().zip(back.values).collect();
    let mut want: Vec<([i32; 3], f32)> = ijk.into_iter().zip(val).collect();
    got.sort_by_key(|p| p.0);
    want.sort_by_key(|p| p.0);
    assert_eq!(got, want);
}

#[test]
fn density_rejects_duplicates_and_negative_values() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.vdb");
    let dup = DensityVoxels {
        voxel_size: 0.1,
        ijk: &[[1, 2, 3], [1, 2, 3]],
        values: &[1.0, 2.0],
    };
    let e = write_density(&path, DENSITY_GRID, &dup).unwrap_err();
    assert!(matches!(e, VdbError::InvalidInput { .. }), "{e}");
    assert!(e.to_string().contains("(1, 2, 3)"), "{e}");
    let neg = DensityVoxels {
        voxel_size: 0.1,
        ijk: &[[1, 2, 3]],
        values: &[-1.0],
    };
    assert!(write_density(&path, DENSITY_GRID, &neg).is_err());
}

#[test]
fn density_reads_in_pyopenvdb() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("density_0001.vdb");
    let (ijk, val) = write_blob(&path);
    let script = r#"
import sys, pyopenvdb as vdb
g = vdb.read(sys.argv[1], "density")
total = sum(v.value for v in g.citerOnValues())
lo, hi = g.evalActiveVoxelBoundingBox()
print(type(g).__name__, g.gridClass, g.activeVoxelCount(), repr(total), *lo, *hi, g.transform.voxelSize()[0], sep="|")
"#;
    let out = pyopenvdb(script, &[&path]);
    let f: Vec<&str> = out.trim().split('|').collect();
    assert_eq!(f[0], "FloatGrid", "{out}");
    assert_eq!(f[1], "fog volume", "{out}");
    assert_eq!(f[2].parse::<usize>().unwrap(), ijk.len());
    let total: f64 = f[3].parse().unwrap();
    let want: f64 = val.iter().map(|&v| f64::from(v)).sum();
    assert!((total - want).abs() < 1e-9 * want, "{total} vs {want}");
    let bounds: Vec<i32> = f[4..10].iter().map(|s| s.parse().unwrap()).collect();
    assert_eq!(bounds, [-20, 10, -3, -13, 13, 4]);
    assert_eq!(f[10].parse::<f64>().unwrap(), 0.05);
}

#[test]
fn single_and_coincident_points_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.vdb");
    for pos in [vec![[0.5f32, -2.0, 3.0]], vec![[1.0f32, 1.0, 1.0]; 5]] {
        let id: Vec<i32> = (0..pos.len() as i32).collect();
        let pts = PointAttributes {
            position: &pos,
            id: Some(&id),
            ..Default::default()
        };
        write_points(&path, &pts, &PointsOptions::default()).unwrap();
        let back = read_points(&path, None).unwrap();
        assert_eq!(back.position, pos);
        let mut got = back.id.unwrap();
        got.sort_unstable();
        assert_eq!(got, id);
        assert!(back.voxel_size > 0.0 && back.voxel_size.is_finite());
    }
}
