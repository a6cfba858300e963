//! `wisp inspect`: the manifest's summary of a cache and, with `--frame`,
//! what that frame's files actually hold.

use std::path::{Path, PathBuf};

use wisp_export::manifest::Bounds;
use wisp_export::Manifest;

use crate::error::CliError;

/// Arguments of `wisp inspect`.
#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// The cache directory (holding manifest.json).
    pub dir: PathBuf,
    /// Also read this frame's files and summarise their contents.
    #[arg(long)]
    pub frame: Option<u32>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `wisp inspect DIR`.
pub fn run(args: &InspectArgs) -> Result<(), CliError> {
    let dir = &args.dir;
    let manifest = wisp_export::read_manifest(dir)?;
    let frame_report = match args.frame {
        Some(n) => frame_report(dir, &manifest, n)?,
        None => Vec::new(),
    };
    if args.json {
        return print_json(dir, &manifest, frame_report);
    }
    print_text(dir, &manifest);
    if let Some(e) = args
        .frame
        .and_then(|n| manifest.frames.iter().find(|e| e.frame == n))
    {
        out!(
            "frame {}    {} particles: {} born and {} died since the frame before",
            e.frame,
            e.count,
            e.births,
            e.deaths
        );
    }
    for r in frame_report {
        out!(
            "frame {}    {}: {} particles, bounds {}, attributes {}",
            args.frame.unwrap_or(0),
            r["file"].as_str().unwrap_or(""),
            r["count"],
            serde_json::to_string(&r["bounds"]).unwrap_or_default(),
            serde_json::to_string(&r["attributes"]).unwrap_or_default()
        );
    }
    Ok(())
}

/// Births and deaths over the run (caches whose count changes): totals,
/// the busiest frames and the peak.
fn print_population(manifest: &Manifest) {
    let f = &manifest.frames;
    let born: u64 = f.iter().map(|e| u64::from(e.births)).sum();
    let died: u64 = f.iter().map(|e| u64::from(e.deaths)).sum();
    let peak = f
        .iter()
        .max_by_key(|e| (e.count, std::cmp::Reverse(e.frame)));
    let (first, last) = (f.first(), f.last());
    if let (Some(peak), Some(first), Some(last)) = (peak, first, last) {
        out!(
            "population  {born} born, {died} died; {} at frame {}, {} at frame {}, peak {} at frame {}",
            first.count,
            first.frame,
            last.count,
            last.frame,
            peak.count,
            peak.frame
        );
    }
}

/// One entry per glb or ply file of frame `n`: count, bounds, attributes.
fn frame_report(
    dir: &Path,
    manifest: &Manifest,
    n: u32,
) -> Result<Vec<serde_json::Value>, CliError> {
    if n < manifest.frame_start || n > manifest.frame_end {
        return Err(CliError::user(format!(
            "--frame {n}: the cache holds frames {}..{}",
            manifest.frame_start, manifest.frame_end
        )));
    }
    let mut report = Vec::new();
    for format in manifest.formats.keys() {
        let Some(path) = manifest.frame_path(dir, format, n) else {
            continue;
        };
        let data = match format.as_str() {
            "glb" => wisp_export::read_glb_frame(&path),
            "ply" => wisp_export::read_ply_frame(&path),
            _ => continue,
        }
        .map_err(|e| CliError::user(e.to_string()))?;
        let bounds = Bounds::of(&data.positions);
        let mut attrs = vec!["position", "color"];
        for (name, present) in [
            ("velocity", data.velocities.is_some()),
            ("id", data.ids.is_some()),
            ("radius", data.radii.is_some()),
            ("age", data.ages.is_some()),
        ] {
            if present {
                attrs.push(name);
            }
        }
        report.push(serde_json::json!({
            "format": format, "file": path.file_name().map(|f| f.to_string_lossy().into_owned()),
            "count": data.len(), "bounds": bounds, "attributes": attrs,
        }));
    }
    Ok(report)
}

fn print_json(
    dir: &Path,
    manifest: &Manifest,
    frame_report: Vec<serde_json::Value>,
) -> Result<(), CliError> {
    let v = serde_json::json!({
        "dir": dir, "scene": manifest.scene, "wisp_version": manifest.wisp_version,
        "fps": manifest.fps, "frame_start": manifest.frame_start, "frame_end": manifest.frame_end,
        "particle_count": manifest.particle_count, "fixed_count": manifest.fixed_count,
        "groups": manifest.groups, "attributes": manifest.attributes,
        "formats": manifest.formats, "bounds": manifest.bounds, "frame": frame_report,
    });
    out!(
        "{}",
        serde_json::to_string_pretty(&v).map_err(|e| CliError::internal(e.to_string()))?
    );
    Ok(())
}

fn fmt_bounds(b: &Option<Bounds>) -> String {
    match b {
        Some(b) => format!(
            "[{:.3}, {:.3}, {:.3}] .. [{:.3}, {:.3}, {:.3}]",
            b.min[0], b.min[1], b.min[2], b.max[0], b.max[1], b.max[2]
        ),
        None => "empty".to_string(),
    }
}

fn print_text(dir: &Path, manifest: &Manifest) {
    out!("cache       {}", dir.display());
    out!("scene       {} ({})", manifest.scene, manifest.scene_hash);
    out!("written by  wisp {}", manifest.wisp_version);
    out!(
        "frames      {}..{} at {} fps ({:.2} s), {} substeps",
        manifest.frame_start,
        manifest.frame_end,
        manifest.fps,
        (manifest.frame_end - manifest.frame_start) as f32 / manifest.fps,
        manifest.substeps
    );
    out!(
        "particles   {}{}",
        manifest.particle_count,
        if manifest.fixed_count {
            " (fixed count)"
        } else {
            " (varying)"
        }
    );
    if !manifest.fixed_count {
        print_population(manifest);
    }
    for g in &manifest.groups {
        out!(
            "  group     {} (ids {}..{})",
            g.name,
            g.first,
            g.first as u64 + g.count as u64
        );
    }
    let attrs: Vec<String> = manifest
        .attributes
        .iter()
        .map(|a| match &a.encoding {
            Some(enc) => format!("{} {} ({enc})", a.name, a.ty),
            None => format!("{} {}", a.name, a.ty),
        })
        .collect();
    out!("attributes  {}", attrs.join(", "));
    for (name, f) in &manifest.formats {
        match (f.extra.get("instance"), f.extra.get("instance_scale")) {
            (Some(m), Some(s)) => out!(
                "format      {name}: {} (instances of {}, scale {s})",
                f.pattern,
                m.as_str().unwrap_or("?")
            ),
            _ => out!("format      {name}: {}", f.pattern),
        }
    }
    out!("bounds      {}", fmt_bounds(&manifest.bounds));
}
