//! The figures and tables of `membrane.analyze`, one SVG per observable after its thesis
//! figure with the CSV behind it, every source overlaid; and the table that puts the thesis's
//! FS numbers beside the measured ones.

use membrane::Leaflet;
use membrane::thickness::ThicknessSample;
use serde_json::{Value, json};

use super::analyze::SourceResults;
use super::z_axis::ZAxis;
use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use crate::plots::xy::{Curve, XyChart, render};

fn leaflet_name(leaflet: Leaflet) -> &'static str {
    match leaflet {
        Leaflet::Upper => "upper",
        Leaflet::Lower => "lower",
    }
}

/// 0 for the upper leaflet, 1 for the lower, in the CSVs.
fn leaflet_index(leaflet: Leaflet) -> f64 {
    match leaflet {
        Leaflet::Upper => 0.0,
        Leaflet::Lower => 1.0,
    }
}

fn chart(title: &str, x_label: &str, y_label: &str, curves: Vec<Curve>) -> XyChart {
    XyChart::of_curves(title, x_label, y_label, curves)
}

fn curve(label: String, points: Vec<(f64, f64)>, dashed: bool) -> Curve {
    Curve {
        label,
        points,
        dashed,
    }
}

/// The z on `axis` of each supported source's silica surface (Eq. 3.2's 50 % point), its mean
/// over the frames in the profiles' frame.
fn surfaces_on<'a>(
    results: &'a [SourceResults],
    axis: &'a ZAxis,
) -> impl Iterator<Item = (&'a SourceResults, f64)> + 'a {
    results.iter().enumerate().filter_map(|(k, r)| {
        let substrate = r.observed.substrate.as_ref()?;
        // A set resumed from a checkpoint of a version before the SP frame (in the FS frame)
        // may have no frame of its own there: the time-averaged profile's surface instead.
        let surface = match substrate.surface_in_profiles_nm {
            estimate if estimate.frames > 0 => estimate.mean,
            _ => substrate.mean_silica_surface_z_nm?,
        };
        Some((r, axis.place(k, surface)))
    })
}

/// A dashed vertical line at each supported source's silica surface across `y_range`, for the
/// profiles against z.
fn silica_surfaces(results: &[SourceResults], axis: &ZAxis, y_range: (f64, f64)) -> Vec<Curve> {
    if !(y_range.0.is_finite() && y_range.1.is_finite()) {
        return Vec::new();
    }
    surfaces_on(results, axis)
        .map(|(r, z)| {
            curve(
                format!("{} silica surface (50 %)", r.label),
                vec![(z, y_range.0), (z, y_range.1)],
                true,
            )
        })
        .collect()
}

/// The smallest and largest y of `curves`.
fn y_extent(curves: &[Curve]) -> (f64, f64) {
    curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.1))
        .filter(|y| y.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
            (lo.min(y), hi.max(y))
        })
}

/// The sources that computed an observable, with their index in `results`; when none did,
/// its figure and CSV are not written.
fn having<'a, T>(
    results: &'a [SourceResults],
    get: impl Fn(&'a SourceResults) -> Option<&'a T>,
) -> Vec<(usize, &'a SourceResults, &'a T)> {
    results
        .iter()
        .enumerate()
        .filter_map(|(k, r)| get(r).map(|o| (k, r, o)))
        .collect()
}

/// Every figure and its CSV. In the CSVs `source` is the index into `results.json`'s results.
pub fn write_all(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    density(ctx, results)?;
    thickness(ctx, results)?;
    order(ctx, results)?;
    fluctuations(ctx, results)?;
    rdf(ctx, results)?;
    msd(ctx, results)?;
    dipole(ctx, results)?;
    pn_angle(ctx, results)?;
    water_layers(ctx, results)?;
    water_diffusion(ctx, results)?;
    substrate(ctx, results)?;
    pressure(ctx, results)
}

/// The silica–bilayer separation z′ (Eq. 3.2) and the waters between silica and bilayer in
/// both readings (Fig. 3.7) against time, with the thesis's SP14 and SP9 z′ dashed.
fn substrate(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let sources = having(results, |r| r.observed.substrate.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    let (mut separation, mut waters, mut rows) = (Vec::new(), Vec::new(), Vec::new());
    let mut span = (f64::INFINITY, f64::NEG_INFINITY);
    for (k, r, sub) in sources {
        let series = |f: &dyn Fn(&membrane::substrate::SubstrateSample) -> f64| {
            sub.samples.iter().map(|s| (s.time_ps, f(s))).collect()
        };
        separation.push(curve(
            format!("{} z′", r.label),
            series(&|s| s.z_prime_nm),
            false,
        ));
        waters.push(curve(
            format!("{} silica to the facing leaflet's P", r.label),
            series(&|s| s.waters_to_leaflet as f64),
            false,
        ));
        waters.push(curve(
            format!("{} silica to the bilayer centre", r.label),
            series(&|s| s.waters_to_centre as f64),
            true,
        ));
        for s in &sub.samples {
            span = (span.0.min(s.time_ps), span.1.max(s.time_ps));
            rows.push(vec![
                k as f64,
                s.time_ps,
                s.silica_surface_z_nm,
                s.facing_phosphorus_z_nm,
                s.z_prime_nm,
                s.waters_to_leaflet as f64,
                s.waters_to_centre as f64,
            ]);
        }
    }
    for (name, z_prime_nm) in [("SP14", 1.39), ("SP9", 0.93)] {
        separation.push(curve(
            format!("thesis {name}: {z_prime_nm} nm"),
            vec![(span.0, z_prime_nm), (span.1, z_prime_nm)],
            true,
        ));
    }
    output::svg(
        ctx,
        "silica_separation.svg",
        render(&chart(
            "Silica–bilayer separation z′ (Eq. 3.2): facing leaflet's mean P z minus the silica 50 % surface",
            "t / ps",
            "z′ / nm",
            separation,
        )),
    )?;
    output::svg(
        ctx,
        "trapped_waters.svg",
        render(&chart(
            "Waters between silica and bilayer (Fig. 3.7), both readings of the region",
            "t / ps",
            "waters",
            waters,
        )),
    )?;
    output::csv(
        ctx,
        "substrate.csv",
        &[
            "source",
            "time_ps",
            "silica_surface_z_nm",
            "facing_phosphorus_z_nm",
            "z_prime_nm",
            "waters_to_leaflet",
            "waters_to_centre",
        ],
        rows,
    )
}

/// P_∥ − P_⊥ against z (Fig. 3.12: each source's profile, taken from its bilayer centre, placed
/// with that centre on the profiles' axis), the running integral σ(z) and σ per profile over
/// time, every md.run source that took profiles overlaid.
fn pressure(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let sources = having(results, |r| r.pressure.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    let axis = ZAxis::of(results);
    let (mut profile, mut running, mut series) = (Vec::new(), Vec::new(), Vec::new());
    let mut rows = Vec::new();
    for (k, r, p) in sources {
        let points = |values: &[f64]| {
            p.z_nm
                .iter()
                .map(|&z| axis.place_from_centre(k, z))
                .zip(values.iter().copied())
                .collect()
        };
        profile.push(curve(
            format!("{} P_∥ − P_⊥", r.label),
            points(&p.lateral_minus_normal_bar),
            false,
        ));
        running.push(curve(
            format!("{} σ(z)", r.label),
            points(&p.running_tension_mn_m),
            false,
        ));
        let mean = p.tension_block_average.map_or(String::new(), |b| {
            format!(" (mean {:.1} ± {:.1})", b.mean, b.standard_error)
        });
        series.push(curve(
            format!("{} σ{mean}", r.label),
            p.time_ps
                .iter()
                .copied()
                .zip(p.tension_mn_m.iter().copied())
                .collect(),
            false,
        ));
        rows.extend((0..p.z_nm.len()).map(|i| {
            vec![
                k as f64,
                p.z_nm[i],
                axis.place_from_centre(k, p.z_nm[i]),
                p.lateral_minus_normal_bar[i],
                p.running_tension_mn_m[i],
            ]
        }));
    }
    let extent = y_extent(&profile);
    profile.extend(silica_surfaces(results, &axis, extent));
    let extent = y_extent(&running);
    running.extend(silica_surfaces(results, &axis, extent));
    output::svg(
        ctx,
        "pressure_profile.svg",
        render(&chart(
            "Lateral pressure profile, mean over the run (Eq. 3.5, Fig. 3.12)",
            axis.label(),
            "P_∥ − P_⊥ / bar",
            profile,
        )),
    )?;
    output::svg(
        ctx,
        "surface_tension_running.svg",
        render(&chart(
            "Running integral σ(z) = −∫ (P_∥ − P_⊥) dz from the bottom of the box",
            axis.label(),
            "σ(z) / (mN/m)",
            running,
        )),
    )?;
    output::svg(
        ctx,
        "surface_tension_series.svg",
        render(&chart(
            "Surface tension of the whole box per profile",
            "t / ps",
            "σ / (mN/m)",
            series,
        )),
    )?;
    output::csv(
        ctx,
        "pressure_profile.csv",
        &[
            "source",
            "z_from_bilayer_centre_nm",
            "z_nm",
            "lateral_minus_normal_bar",
            "running_tension_mn_m",
        ],
        rows,
    )
}

/// Mean P→N angle to the leaflet's outward normal against the z of P (Fig. 3.17), with the
/// thesis's "near 71°" dashed.
fn pn_angle(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let sources = having(results, |r| r.observed.pn_angle.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    let axis = ZAxis::of(results);
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
    for (k, r, a) in sources {
        let points: Vec<(f64, f64)> = (0..a.z_nm.len())
            .filter(|&i| a.samples[i] > 0)
            .map(|i| (axis.place(k, a.z_nm[i]), a.mean_angle_deg[i]))
            .collect();
        for (z, _) in &points {
            low = low.min(*z);
            high = high.max(*z);
        }
        curves.push(curve(format!("{} P→N angle", r.label), points, false));
        rows.extend((0..a.z_nm.len()).map(|i| {
            vec![
                k as f64,
                axis.place(k, a.z_nm[i]),
                a.samples[i] as f64,
                a.mean_angle_deg[i],
                a.sd_angle_deg[i],
                a.mean_cos_theta[i],
            ]
        }));
    }
    if low.is_finite() {
        curves.push(curve(
            "thesis: near 71°".into(),
            vec![(low, 71.0), (high, 71.0)],
            true,
        ));
    }
    let extent = y_extent(&curves);
    curves.extend(silica_surfaces(results, &axis, extent));
    output::svg(
        ctx,
        "pn_angle.svg",
        render(&chart(
            "P→N angle to the outward normal, by the z of P (Fig. 3.17)",
            &format!("{} (of P)", axis.label()),
            "angle / °",
            curves,
        )),
    )?;
    output::csv(
        ctx,
        "pn_angle.csv",
        &[
            "source",
            "z_nm",
            "samples",
            "mean_angle_deg",
            "sd_angle_deg",
            "mean_cos_theta",
        ],
        rows,
    )
}

/// Residency N(t)/N₀ and lateral MSD of the resident waters of each layer (Figs 3.21, 3.22).
fn water_layers(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let sources = having(results, |r| r.observed.water_layers.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    let (mut residency, mut msd) = (Vec::new(), Vec::new());
    let mut rows = Vec::new();
    for (k, r, w) in sources {
        for (l, layer) in w.layers.iter().enumerate() {
            let label = format!("{} layer {}", r.label, layer.name);
            residency.push(curve(
                label.clone(),
                w.lag_ps
                    .iter()
                    .copied()
                    .zip(layer.residency.iter().copied())
                    .collect(),
                k > 0,
            ));
            msd.push(curve(
                label,
                w.lag_ps
                    .iter()
                    .copied()
                    .zip(layer.msd_nm2.iter().copied())
                    .collect(),
                k > 0,
            ));
            rows.extend(w.lag_ps.iter().enumerate().map(|(i, lag)| {
                vec![
                    k as f64,
                    l as f64,
                    *lag,
                    layer.residency.get(i).copied().unwrap_or(f64::NAN),
                    layer.msd_nm2.get(i).copied().unwrap_or(f64::NAN),
                ]
            }));
        }
    }
    output::svg(
        ctx,
        "water_residency.svg",
        render(&chart(
            "Continuous residency of water in its layer (Figs 3.21b, 3.22b)",
            "t / ps",
            "N(t)/N₀",
            residency,
        )),
    )?;
    output::svg(
        ctx,
        "water_layer_msd.svg",
        render(&chart(
            "Lateral MSD of the waters resident in their layer (Figs 3.21a, 3.22a)",
            "t / ps",
            "MSD / nm²",
            msd,
        )),
    )?;
    output::csv(
        ctx,
        "water_layers.csv",
        &["source", "layer", "lag_ps", "residency", "msd_nm2"],
        rows,
    )
}

/// 3-D MSD of the water oxygens (bulk self-diffusion).
fn water_diffusion(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let sources = having(results, |r| r.observed.water_diffusion.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    for (k, r, w) in sources {
        curves.push(curve(
            format!("{} water O", r.label),
            w.lag_ps
                .iter()
                .copied()
                .zip(w.msd_nm2.iter().copied())
                .collect(),
            false,
        ));
        rows.extend(
            w.lag_ps
                .iter()
                .zip(&w.msd_nm2)
                .map(|(lag, m)| vec![k as f64, *lag, *m]),
        );
    }
    output::svg(
        ctx,
        "water_diffusion.svg",
        render(&chart(
            "3-D MSD of water oxygens, centre-of-mass drift removed",
            "t / ps",
            "MSD / nm²",
            curves,
        )),
    )?;
    output::csv(
        ctx,
        "water_diffusion.csv",
        &["source", "lag_ps", "msd_nm2"],
        rows,
    )
}

/// Mass density of each group against z on the profiles' axis (Figs 3.3, 3.11, 3.14).
fn density(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    let sources = having(results, |r| r.observed.density.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    let axis = ZAxis::of(results);
    for (k, r, d) in sources {
        for (g, group) in d.groups.iter().enumerate() {
            let points = d
                .z_nm
                .iter()
                .map(|&z| axis.place(k, z))
                .zip(group.mass_density_g_cm3.iter().copied());
            curves.push(curve(
                format!("{} {}", r.label, group.group),
                points.collect(),
                k > 0,
            ));
            for (i, z) in d.z_nm.iter().enumerate() {
                rows.push(vec![
                    k as f64,
                    g as f64,
                    axis.place(k, *z),
                    group.number_density_nm3[i],
                    group.mass_density_g_cm3[i],
                    group
                        .electron_density_e_nm3
                        .as_ref()
                        .map_or(f64::NAN, |e| e[i]),
                ]);
            }
        }
    }
    let extent = y_extent(&curves);
    curves.extend(silica_surfaces(results, &axis, extent));
    output::svg(
        ctx,
        "density.svg",
        render(&chart(
            "Mass density profiles (Figs 3.3, 3.11, 3.14)",
            axis.label(),
            "ρ / (g/cm³)",
            curves,
        )),
    )?;
    output::csv(
        ctx,
        "density.csv",
        &[
            "source",
            "group",
            "z_nm",
            "number_density_nm3",
            "mass_density_g_cm3",
            "electron_density_e_nm3",
        ],
        rows,
    )
}

/// Δz P–P against time (Fig. 3.9 a–c), and each leaflet's mean P z on the profiles' axis with
/// the silica surface (Fig. 3.9 d–f).
fn thickness(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let mut curves = Vec::new();
    let mut heights = Vec::new();
    let mut rows = Vec::new();
    let sources = having(results, |r| r.observed.thickness.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    let axis = ZAxis::of(results);
    let mut span = (f64::INFINITY, f64::NEG_INFINITY);
    for (k, r, t) in sources {
        let samples = &t.samples;
        for (leaflet, z) in [
            ("upper", (|s| s.upper_z_nm) as fn(&ThicknessSample) -> f64),
            ("lower", |s| s.lower_z_nm),
        ] {
            heights.push(curve(
                format!("{} {leaflet} leaflet ⟨z_P⟩", r.label),
                samples
                    .iter()
                    .map(|s| (s.time_ps, axis.place(k, z(s))))
                    .collect(),
                false,
            ));
        }
        for s in samples {
            span = (span.0.min(s.time_ps), span.1.max(s.time_ps));
        }
        curves.push(curve(
            format!("{} Δz P–P", r.label),
            samples
                .iter()
                .map(|s| (s.time_ps, s.thickness_nm))
                .collect(),
            false,
        ));
        rows.extend(samples.iter().map(|s| {
            vec![
                k as f64,
                s.time_ps,
                s.thickness_nm,
                axis.place(k, s.upper_z_nm),
                axis.place(k, s.lower_z_nm),
                s.area_per_lipid_nm2,
            ]
        }));
    }
    if span.0.is_finite() {
        heights.extend(surfaces_on(results, &axis).map(|(r, z)| {
            curve(
                format!("{} silica surface (50 %)", r.label),
                vec![(span.0, z), (span.1, z)],
                true,
            )
        }));
    }
    output::svg(
        ctx,
        "leaflet_heights.svg",
        render(&chart(
            "Mean P z of each leaflet with respect to the silica support (Fig. 3.9 d–f)",
            "t / ps",
            axis.label(),
            heights,
        )),
    )?;
    output::svg(
        ctx,
        "thickness.svg",
        render(&chart(
            "Bilayer thickness (Eq. 3.3): mean z of P, upper minus lower leaflet",
            "t / ps",
            "Δz / nm",
            curves,
        )),
    )?;
    output::csv(
        ctx,
        "thickness.csv",
        &[
            "source",
            "time_ps",
            "thickness_nm",
            "upper_z_nm",
            "lower_z_nm",
            "area_per_lipid_nm2",
        ],
        rows,
    )
}

/// −S_CD per carbon for each chain (Eq. 3.4, Fig. 3.10).
fn order(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    let sources = having(results, |r| r.observed.order.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    for (k, r, o) in sources {
        for (c, chain) in o.chains.iter().enumerate() {
            curves.push(curve(
                format!("{} {}", r.label, chain.chain),
                chain
                    .carbons
                    .iter()
                    .map(|o| (f64::from(o.carbon), o.minus_s_cd))
                    .collect(),
                c > 0,
            ));
            rows.extend(chain.carbons.iter().map(|o| {
                vec![
                    k as f64,
                    c as f64,
                    f64::from(o.carbon),
                    o.s_cd,
                    o.minus_s_cd,
                ]
            }));
        }
    }
    output::svg(
        ctx,
        "order.svg",
        render(&chart(
            "Acyl-chain order parameter (Eq. 3.4)",
            "carbon",
            "−S_CD",
            curves,
        )),
    )?;
    output::csv(
        ctx,
        "order.csv",
        &["source", "chain", "carbon", "s_cd", "minus_s_cd"],
        rows,
    )
}

/// Probability density of P z per leaflet with its Gaussian fit (Fig. 3.13 a–c).
fn fluctuations(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    let sources = having(results, |r| r.observed.fluctuations.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    for (k, r, f) in sources {
        for d in &f.distributions {
            let name = leaflet_name(d.leaflet);
            let fwhm = d
                .gaussian
                .map_or(String::new(), |g| format!(", FWHM {:.3} nm", g.fwhm));
            let points = d
                .z_nm
                .iter()
                .copied()
                .zip(d.probability_density_per_nm.iter().copied());
            curves.push(curve(
                format!("{} {name}{fwhm}", r.label),
                points.collect(),
                false,
            ));
            rows.extend(
                d.z_nm
                    .iter()
                    .zip(&d.probability_density_per_nm)
                    .map(|(z, p)| vec![k as f64, leaflet_index(d.leaflet), *z, *p]),
            );
        }
    }
    output::svg(
        ctx,
        "fluctuations.svg",
        render(&chart(
            "Out-of-plane fluctuations: P z per leaflet (Fig. 3.13)",
            "z / nm",
            "P(z) / nm⁻¹",
            curves,
        )),
    )?;
    output::csv(
        ctx,
        "fluctuations.csv",
        &["source", "leaflet", "z_nm", "probability_density_per_nm"],
        rows,
    )
}

/// g(r) of water oxygens around P, both leaflets together (Fig. 3.15).
fn rdf(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    let sources = having(results, |r| r.observed.rdf.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    for (k, r, g) in sources {
        for c in &g.curves {
            let which = c.leaflet.map_or(-1.0, leaflet_index);
            if c.leaflet.is_none() {
                let points = c.r_nm.iter().copied().zip(c.g.iter().copied());
                curves.push(curve(format!("{} g(r)", r.label), points.collect(), false));
            }
            rows.extend(
                c.r_nm
                    .iter()
                    .zip(&c.g)
                    .map(|(radius, g)| vec![k as f64, which, *radius, *g]),
            );
        }
    }
    output::svg(
        ctx,
        "rdf.svg",
        render(&chart(
            "Water oxygen around lipid P (Fig. 3.15)",
            "r / nm",
            "g(r)",
            curves,
        )),
    )?;
    output::csv(ctx, "rdf.csv", &["source", "leaflet", "r_nm", "g"], rows)
}

/// Lateral MSD per leaflet of P and the terminal carbons (Fig. 3.18).
fn msd(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    if results.iter().all(|r| r.observed.msd.is_empty()) {
        return Ok(());
    }
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    for (k, r) in results.iter().enumerate() {
        for (g, m) in r.observed.msd.iter().enumerate() {
            for l in &m.leaflets {
                let name = leaflet_name(l.leaflet);
                let points = m.lag_ps.iter().copied().zip(l.msd_nm2.iter().copied());
                curves.push(curve(
                    format!("{} {} {name}", r.label, m.group),
                    points.collect(),
                    l.leaflet == Leaflet::Lower,
                ));
                rows.extend(
                    m.lag_ps.iter().zip(&l.msd_nm2).map(|(lag, v)| {
                        vec![k as f64, g as f64, leaflet_index(l.leaflet), *lag, *v]
                    }),
                );
            }
        }
    }
    output::svg(
        ctx,
        "msd.svg",
        render(&chart(
            "Lateral mean square displacement (Eq. 3.7), leaflet drift removed",
            "lag / ps",
            "MSD / nm²",
            curves,
        )),
    )?;
    output::csv(
        ctx,
        "msd.csv",
        &["source", "group", "leaflet", "lag_ps", "msd_nm2"],
        rows,
    )
}

/// Water dipole orientation against z, unweighted and weighted by the water density (Fig. 3.16).
fn dipole(ctx: &mut JobContext, results: &[SourceResults]) -> Result<(), JobError> {
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    let sources = having(results, |r| r.observed.dipole.as_ref());
    if sources.is_empty() {
        return Ok(());
    }
    let axis = ZAxis::of(results);
    for (k, r, d) in sources {
        let placed = |values: &[f64]| -> Vec<(f64, f64)> {
            d.z_nm
                .iter()
                .map(|&z| axis.place(k, z))
                .zip(values.iter().copied())
                .collect()
        };
        curves.push(curve(
            format!("{} ⟨cos θ⟩", r.label),
            placed(&d.mean_cos_theta),
            false,
        ));
        curves.push(curve(
            format!("{} ⟨cos θ⟩ ρ_water", r.label),
            placed(&d.weighted_cos_theta_g_cm3),
            true,
        ));
        rows.extend((0..d.z_nm.len()).map(|i| {
            vec![
                k as f64,
                axis.place(k, d.z_nm[i]),
                d.mean_cos_theta[i],
                d.water_mass_density_g_cm3[i],
                d.weighted_cos_theta_g_cm3[i],
            ]
        }));
    }
    let extent = y_extent(&curves);
    curves.extend(silica_surfaces(results, &axis, extent));
    output::svg(
        ctx,
        "dipole.svg",
        render(&chart(
            "Water dipole orientation (Eq. 3.6, Fig. 3.16)",
            axis.label(),
            "⟨cos θ⟩, ⟨cos θ⟩·ρ / (g/cm³)",
            curves,
        )),
    )?;
    output::csv(
        ctx,
        "dipole.csv",
        &[
            "source",
            "z_nm",
            "mean_cos_theta",
            "water_mass_density_g_cm3",
            "weighted_cos_theta_g_cm3",
        ],
        rows,
    )
}

/// One row of the comparison: a thesis FS number (its 150 ns run) beside the measured one.
struct Comparison {
    quantity: &'static str,
    unit: &'static str,
    thesis: f64,
    source: String,
    measured: Option<f64>,
    /// The standard deviation over frames or lipids, where the thesis prints one.
    spread: Option<f64>,
    frames: usize,
    span_ps: f64,
}

/// Table 3.9's FS lateral D of water per region (10⁻⁵ cm²/s) with the fit window the thesis
/// used for it (lags up to 0.3 ns for regions 3 and 4, 1 ns for the others).
const TABLE_3_9_FS: [(&str, &str, f64, f64); 5] = [
    (
        "1",
        "D water layer 1, FS definitions I (Table 3.9)",
        2.58,
        1_000.0,
    ),
    (
        "2",
        "D water layer 2, FS definitions I (Table 3.9)",
        0.78,
        1_000.0,
    ),
    (
        "3",
        "D water layer 3, FS definitions I (Table 3.9)",
        0.073,
        300.0,
    ),
    (
        "4",
        "D water layer 4, FS definitions I (Table 3.9)",
        0.060,
        300.0,
    ),
    (
        "5",
        "D water layer 5, FS definitions I (Table 3.9)",
        0.63,
        1_000.0,
    ),
];

/// The whole-box surface tension (FS 8.6 dyn/cm), the P→N angle ("relatively constant near
/// 71°", Fig. 3.17) and, for layers of the FS definitions I, Table 3.9's water D beside the
/// measured ones.
fn pn_and_layer_comparisons(results: &[SourceResults], rows: &mut Vec<Comparison>) {
    for r in results {
        if let Some(p) = &r.pressure {
            rows.push(Comparison {
                quantity: "surface tension, whole box (Eq. 3.5; spread: block-averaged SE)",
                unit: "dyn/cm",
                thesis: 8.6,
                source: r.label.clone(),
                measured: Some(p.tension_mean_mn_m).filter(|v| v.is_finite()),
                spread: p
                    .tension_block_average
                    .map(|b| b.standard_error)
                    .filter(|v| v.is_finite()),
                frames: r.observed.frames,
                span_ps: r.observed.span_ps,
            });
        }
        let mut row = |quantity, unit, thesis, measured: Option<f64>| {
            rows.push(Comparison {
                quantity,
                unit,
                thesis,
                source: r.label.clone(),
                measured: measured.filter(|v| v.is_finite()),
                spread: None,
                frames: r.observed.frames,
                span_ps: r.observed.span_ps,
            });
        };
        if let Some(a) = &r.observed.pn_angle {
            for l in &a.leaflets {
                let quantity = match l.leaflet {
                    Leaflet::Upper => "P→N angle to the outward normal, upper (Fig. 3.17)",
                    Leaflet::Lower => "P→N angle to the outward normal, lower (Fig. 3.17)",
                };
                row(quantity, "deg", 71.0, Some(l.mean_angle_deg));
            }
        }
        let Some(w) = &r.observed.water_layers else {
            continue;
        };
        let fs_i = membrane::water_layers::fs_layers_i();
        for (name, quantity, thesis, to_ps) in TABLE_3_9_FS {
            // Only a layer of the thesis's definition, whatever it is called.
            let Some(layer) = w.layers.iter().find(|l| {
                fs_i.iter()
                    .any(|d| d.name == name && d.from_nm == l.from_nm && d.to_nm == l.to_nm)
            }) else {
                continue;
            };
            let measured = layer
                .fits
                .iter()
                .find(|f| f.from_ps == 0.0 && f.to_ps == to_ps)
                .and_then(|f| f.fit.as_ref())
                .map(|f| f.d_1e5_cm2_s);
            row(quantity, "1e-5 cm2/s", thesis, measured);
        }
    }
}

/// The FS values of Tables 3.2 and 3.4–3.7 and Fig. 3.13 beside each source's measurement,
/// written as `thesis_comparison.csv` and returned for the summary. The thesis's values come
/// from 150 ns; the table states each source's analysed span, never extrapolated.
pub fn thesis_comparison(
    ctx: &mut JobContext,
    results: &[SourceResults],
) -> Result<Value, JobError> {
    let mut rows = Vec::new();
    for r in results {
        let mut row = |quantity, unit, thesis, measured: Option<f64>, spread: Option<f64>| {
            rows.push(Comparison {
                quantity,
                unit,
                thesis,
                source: r.label.clone(),
                measured: measured.filter(|v| v.is_finite()),
                spread: spread.filter(|v| v.is_finite()),
                frames: r.observed.frames,
                span_ps: r.observed.span_ps,
            });
        };
        if let Some(t) = &r.observed.thickness {
            row(
                "thickness P-P (Table 3.2)",
                "nm",
                3.57,
                Some(t.thickness_nm.mean),
                Some(t.thickness_nm.sd),
            );
            row(
                "area per lipid (NVT, fixed)",
                "nm2",
                0.601,
                Some(t.area_per_lipid_nm2.mean),
                None,
            );
        }
        if let Some(f) = &r.observed.fluctuations {
            for (d, thesis_fwhm) in f.distributions.iter().zip([0.66, 0.65]) {
                let quantity = match d.leaflet {
                    Leaflet::Upper => "P z FWHM upper (Fig. 3.13)",
                    Leaflet::Lower => "P z FWHM lower (Fig. 3.13)",
                };
                row(
                    quantity,
                    "nm",
                    thesis_fwhm,
                    d.gaussian.map(|g| g.fwhm),
                    None,
                );
            }
            for (l, thesis_mean) in f.leaflets.iter().zip([1.78, -1.78]) {
                let (mean, sd) = match l.leaflet {
                    Leaflet::Upper => (
                        "P z mean upper (Table 3.4)",
                        "P z per-lipid SD upper (Table 3.4)",
                    ),
                    Leaflet::Lower => (
                        "P z mean lower (Table 3.4)",
                        "P z per-lipid SD lower (Table 3.4)",
                    ),
                };
                row(mean, "nm", thesis_mean, Some(l.mean_z_nm), None);
                row(sd, "nm", 0.24, Some(l.mean_sd_z_nm), None);
            }
        }
        let rdf_curves = r.observed.rdf.iter().flat_map(|g| &g.curves);
        for c in rdf_curves.filter(|c| c.leaflet.is_some()) {
            let upper = c.leaflet == Some(Leaflet::Upper);
            let (first, second) = if upper {
                (
                    "waters per lipid within 0.44 nm of P, upper (Table 3.5)",
                    "waters per lipid within 0.68 nm of P, upper (Table 3.5)",
                )
            } else {
                (
                    "waters per lipid within 0.44 nm of P, lower (Table 3.5)",
                    "waters per lipid within 0.68 nm of P, lower (Table 3.5)",
                )
            };
            row(
                first,
                "1",
                5.3,
                Some(c.distinct_coordination_at(0.44)),
                None,
            );
            row(
                second,
                "1",
                13.0,
                Some(c.distinct_coordination_at(0.68)),
                None,
            );
        }
        if let Some(p) = r.observed.msd.iter().find(|m| m.group == "P") {
            for l in &p.leaflets {
                for w in &l.fits {
                    let upper = l.leaflet == Leaflet::Upper;
                    let (quantity, thesis) = match ((w.from_ps, w.to_ps), upper) {
                        ((2_000.0, 10_000.0), true) => {
                            ("D of P, 2-10 ns, upper (Table 3.6)", 0.409)
                        }
                        ((2_000.0, 10_000.0), false) => {
                            ("D of P, 2-10 ns, lower (Table 3.6)", 0.415)
                        }
                        ((10_000.0, 50_000.0), true) => {
                            ("D of P, 10-50 ns, upper (Table 3.7)", 0.263)
                        }
                        ((10_000.0, 50_000.0), false) => {
                            ("D of P, 10-50 ns, lower (Table 3.7)", 0.278)
                        }
                        _ => continue,
                    };
                    row(
                        quantity,
                        "1e-7 cm2/s",
                        thesis,
                        w.fit.map(|f| f.d_1e7_cm2_s),
                        None,
                    );
                }
            }
        }
    }
    pn_and_layer_comparisons(results, &mut rows);
    let mut text =
        String::from("quantity,unit,thesis_fs_150ns,source,measured,spread,frames,span_ps\n");
    let cell = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    for c in &rows {
        text.push_str(&format!(
            "\"{}\",{},{},\"{}\",{},{},{},{}\n",
            c.quantity,
            c.unit,
            c.thesis,
            c.source.replace('"', "'"),
            cell(c.measured),
            cell(c.spread),
            c.frames,
            c.span_ps
        ));
    }
    ctx.write_artifact("thesis_comparison.csv", "text/csv", text.as_bytes())?;
    Ok(json!(
        rows.iter()
            .map(|c| json!({
                "quantity": c.quantity,
                "unit": c.unit,
                "thesis_fs_150ns": c.thesis,
                "source": c.source,
                "measured": c.measured,
                "spread": c.spread,
                "frames": c.frames,
                "span_ps": c.span_ps,
            }))
            .collect::<Vec<_>>()
    ))
}
