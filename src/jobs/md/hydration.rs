//! `silica.hydration`: the water mass density profile on a silica slab (thesis 3.3.2, Fig. 3.4)
//! from the trajectories of finished md.runs of a hydrated slab (issue 17 item 8), through
//! [`membrane::hydration`]: water and silica density from the slab's centre, the slab's 50 %
//! surfaces, bulk water beside the thesis's 1.03 g/cm³, the adsorption peaks and the pore water.

use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::{check, parse};
use crate::plots::xy::{Curve, XyChart, render};
use md::selection::Selection;
use membrane::hydration::{Hydration, HydrationProfile};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

/// The thesis's bulk water density away from the silica (Fig. 3.4), g/cm³.
const THESIS_BULK_WATER_G_CM3: f64 = 1.03;

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HydrationSource {
    /// A succeeded or cancelled md.run whose trajectory stores the silica and the water.
    pub job: String,
    #[serde(default)]
    pub label: Option<String>,
}

fn one() -> usize {
    1
}
fn default_bin() -> f64 {
    0.5
}

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HydrationSpec {
    /// 1–8 runs, overlaid.
    pub sources: Vec<HydrationSource>,
    /// The first frame analysed (default 0).
    #[serde(default)]
    pub first_frame: usize,
    /// The last frame analysed (default: the trajectory's last).
    #[serde(default)]
    pub last_frame: Option<usize>,
    /// Every `stride`-th frame from `first_frame` (default 1).
    #[serde(default = "one")]
    pub stride: usize,
    /// Slab width of the profiles, Å (default 0.5).
    #[serde(default = "default_bin")]
    pub bin_angstrom: f64,
}

pub fn validate(spec: &Value, _limits: &Limits) -> Result<(), FieldError> {
    let s: HydrationSpec = parse(spec)?;
    if !(1..=8).contains(&s.sources.len()) {
        return Err(FieldError::new("sources", "give 1 to 8 md.run jobs"));
    }
    if s.stride == 0 {
        return Err(FieldError::new("stride", "must be at least 1"));
    }
    if s.last_frame.is_some_and(|last| last < s.first_frame) {
        return Err(FieldError::new("last_frame", "is before first_frame"));
    }
    check("bin_angstrom", s.bin_angstrom, 0.05, 10.0)
}

fn failed(message: impl Into<String>) -> JobError {
    JobError::Failed(message.into())
}

/// One source's profile.
fn profile(s: &HydrationSpec, index: usize, ctx: &JobContext) -> Result<Hydration, JobError> {
    let field = format!("sources[{index}].job");
    let id = &s.sources[index].job;
    let topology = super::run_topology(ctx, &field, id)?;
    let fail = |why: String| failed(format!("{field}: job {id}: {why}"));
    if topology.box_varies {
        return Err(fail(
            "ran under a barostat; the profile is measured at constant volume (run an NVT \
             md.run chained from it)"
                .into(),
        ));
    }
    let positions_nm = topology.pdb.positions_nm();
    let group = |text: &str| {
        let selection = Selection::parse(text).expect("a valid built-in selection");
        let mut member = vec![false; topology.pdb.atoms.len()];
        for i in selection.atoms(&topology.pdb, &positions_nm) {
            member[i] = true;
        }
        member
    };
    let (silica, water) = (group(&membrane::groups::silica_group().1), group("water"));
    let open = || {
        std::fs::File::open(&topology.trajectory)
            .map(std::io::BufReader::new)
            .map_err(|e| fail(format!("no trajectory: {e}")))
    };
    // Which atoms the trajectory stores: its topology, read with the first frame.
    let (stored, _) =
        traj::stream_frames(open()?, 1, |_| Ok(())).map_err(|e| fail(e.to_string()))?;
    let particles: Vec<usize> = stored.particle.iter().map(|&p| p as usize).collect();
    let pick = |member: &[bool]| -> Vec<usize> {
        (particles.iter().enumerate())
            .filter(|(_, atom)| member[**atom])
            .map(|(k, _)| k)
            .collect()
    };
    let masses = particles.iter().map(|&a| topology.masses_amu[a]).collect();
    let mut accumulator =
        HydrationProfile::new(pick(&silica), pick(&water), masses, s.bin_angstrom * 0.1)
            .map_err(|e| fail(format!("{e} stored in the trajectory")))?;
    let last = s.last_frame.unwrap_or(usize::MAX);
    let (mut frame_index, mut positions) = (0usize, Vec::new());
    traj::stream_frames(open()?, usize::MAX, |frame| {
        let k = frame_index;
        frame_index += 1;
        if k < s.first_frame || k > last || !(k - s.first_frame).is_multiple_of(s.stride) {
            return Ok(());
        }
        if ctx.is_cancelled() {
            return Err(traj::TrajError::Format("cancelled".into()));
        }
        positions.clear();
        positions
            .extend((frame.positions.chunks_exact(3)).map(|p| [p[0], p[1], p[2]].map(f64::from)));
        accumulator.add_frame(&positions, topology.box_nm);
        Ok(())
    })
    .map_err(|e| {
        if ctx.is_cancelled() {
            JobError::Cancelled
        } else {
            fail(e.to_string())
        }
    })?;
    accumulator.finish().map_err(|e| fail(e.to_string()))
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: HydrationSpec = parse(spec).map_err(|e| failed(e.to_string()))?;
    let mut results = Vec::new();
    for index in 0..s.sources.len() {
        results.push(profile(&s, index, ctx)?);
        ctx.progress(0.9 * (index + 1) as f64 / s.sources.len() as f64);
    }
    let label =
        |k: usize| (s.sources[k].label.clone()).unwrap_or_else(|| format!("source {}", k + 1));
    write_plot(ctx, &results, &label)?;
    write_table(ctx, &results)?;
    let to_angstrom = |nm: f64| nm * 10.0;
    let summary = json!({
        "sources": results.iter().enumerate().map(|(k, h)| json!({
            "label": label(k),
            "job": s.sources[k].job,
            "frames": h.frames,
            "silica_surfaces_angstrom": h.silica_surfaces_nm.map(|f| f.map(to_angstrom)),
            "bulk_water_g_cm3": h.bulk_water_g_cm3,
            "adsorption_peaks": h.adsorption_peaks.map(|p| p.map(|(z, rho)| json!({"z_angstrom": to_angstrom(z), "g_cm3": rho}))),
            "waters_in_slab": h.waters_in_slab,
        })).collect::<Vec<_>>(),
        "thesis": {"bulk_water_g_cm3": THESIS_BULK_WATER_G_CM3, "run_ns": 10.0},
        "conventions": results.first().map(|h| &h.conventions),
    });
    output::json(
        ctx,
        "results.json",
        &json!({"kind": "silica.hydration", "spec": spec, "summary": summary, "profiles": results}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}

/// Fig. 3.4: water density from the silica's centre, the silica dashed, the thesis's bulk.
fn write_plot(
    ctx: &mut JobContext,
    results: &[Hydration],
    label: &dyn Fn(usize) -> String,
) -> Result<(), JobError> {
    let mut curves = Vec::new();
    for (k, h) in results.iter().enumerate() {
        let points = |values: &[f64]| -> Vec<(f64, f64)> {
            (h.z_nm.iter().zip(values))
                .map(|(z, rho)| (z * 10.0, *rho))
                .collect()
        };
        curves.push(Curve {
            label: format!("{}: water", label(k)),
            points: points(&h.water_g_cm3),
            dashed: false,
        });
        curves.push(Curve {
            label: format!("{}: silica", label(k)),
            points: points(&h.silica_g_cm3),
            dashed: true,
        });
    }
    if let Some(h) = results.first() {
        let ends =
            [h.z_nm[0], h.z_nm[h.z_nm.len() - 1]].map(|z| (z * 10.0, THESIS_BULK_WATER_G_CM3));
        curves.push(Curve {
            label: "thesis bulk water 1.03 g/cm³".into(),
            points: ends.to_vec(),
            dashed: true,
        });
    }
    output::svg(
        ctx,
        "hydration.svg",
        render(&XyChart::of_curves(
            "Water on silica (Fig. 3.4)",
            "z from the silica's centre (Å)",
            "mass density (g/cm³)",
            curves,
        )),
    )
}

fn write_table(ctx: &mut JobContext, results: &[Hydration]) -> Result<(), JobError> {
    let mut header = vec!["z_angstrom".to_string()];
    for k in 0..results.len() {
        header.push(format!("water_g_cm3_{k}"));
        header.push(format!("silica_g_cm3_{k}"));
    }
    let longest = results.iter().map(|h| h.z_nm.len()).max().unwrap_or(0);
    let rows = (0..longest).map(|i| {
        let z = results
            .iter()
            .find_map(|h| h.z_nm.get(i))
            .copied()
            .unwrap_or(f64::NAN);
        let mut row = vec![z * 10.0];
        for h in results {
            row.push(h.water_g_cm3.get(i).copied().unwrap_or(f64::NAN));
            row.push(h.silica_g_cm3.get(i).copied().unwrap_or(f64::NAN));
        }
        row
    });
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    output::csv(ctx, "hydration.csv", &header, rows)
}
