//! Luminaires: point sources with a luminous intensity distribution (isotropic point lights,
//! spot lights, and IES LM-63 photometric files), as a lighting design places them.
//!
//! Role: the plain description the loaders produce (`read_json` for a luminaire file; users of
//! the library may build [`Luminaire`]s by hand) and its evaluation: the luminous intensity
//! toward a direction ([`Luminaire::candela`]), the total flux ([`Luminaire::flux_lm`]) and the
//! unoccluded illuminance at a point ([`Luminaire::unoccluded`]). Visibility is the caller's
//! (the first shot into the solvers, the final gather, the meter and the path tracer each
//! cast their own shadow ray toward [`Luminaire::position`]): a point source's direct light is
//! exact with one ray.
//!
//! Units follow LM-63: intensities in candela, flux in lumens. A run with `--photometric`
//! reads everything in photometric units (Ke in cd/m^2, results in lux), so a candela is a
//! candela; a radiometric run converts at the maximum luminous efficacy, 683 lm/W (the
//! definition of the candela at 555 nm), so 1 cd = 1/683 W/sr ([`unit_scale`]). `color` is
//! relative and normalized to CIE Y = 1 (0.2126 R + 0.7152 G + 0.0722 B), so the luminous
//! values are the stated ones whatever the colour.
//!
//! The luminaire's frame (`world_from_luminaire`): its local -z is the photometric axis
//! (nadir, where an IES file's vertical angle 0 points; a spot's axis), local +x the 0-degree
//! horizontal plane (an IES file's C0, the luminaire's length), +y the C90 plane. A luminaire
//! file gives the axis as `direction` (or a point to `aim` at) and `rotation` in degrees about
//! it; C0 is then the world x axis projected onto the plane across the axis (the world z axis
//! when the axis is along x), turned by `rotation` degrees about the luminaire's up axis,
//! C0 toward C90 (counter-clockwise seen from above, as LM-63's horizontal angles run).
//! IES files of photometric type B (floodlights) and A take the same frame: their polar axis
//! is local y (type B, the luminaire's width) or local x (type A, its length) and their beam
//! axis (V = H = 0) is the photometric axis -z; `ies.rs`'s module doc gives the angles.
//!
//! Invariants after [`Luminaire::validate`]: finite position, an orthonormal right-handed
//! frame, finite non-negative scale and colour, spot angles with 0 <= inner <= outer <= 180.
//!
//! References: IES LM-63-2002 (the file format, `ies.rs`); CIE 171:2006, test case 5.2 (a
//! point source over a plane, the inverse-square cosine law E = I cos(theta) / d^2).

use super::ies::Photometry;
use crate::error::{Error, Result};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::Path;

/// Lumens per watt at 555 nm: what a radiometric run converts candela with.
pub const LUMENS_PER_WATT: f64 = 683.0;

/// CIE Y weights of linear RGB (Rec. 709 primaries): what `color` is normalized with.
pub const LUMINANCE_WEIGHTS: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// How a luminaire's intensity varies with direction, before its scale.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Distribution {
    /// The same intensity everywhere (1 before the scale).
    Isotropic,
    /// 1 within `inner_deg` of the axis, 0 beyond `outer_deg`, a smoothstep in cos(theta)
    /// between (as pbrt's spot light), half-angles in degrees.
    Spot {
        /// Half-angle of the full-intensity cone.
        inner_deg: f64,
        /// Half-angle beyond which nothing is emitted.
        outer_deg: f64,
    },
    /// As `Spot`, but linear in the angle between the cones (Mitsuba's spot light), half-angles
    /// in degrees.
    LinearSpot {
        /// Half-angle of the full-intensity cone.
        inner_deg: f64,
        /// Half-angle beyond which nothing is emitted.
        outer_deg: f64,
    },
    /// A measured distribution in candela (the table's own values before the scale).
    Ies(Box<Photometry>),
}

/// One point luminaire.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Luminaire {
    /// Name, for messages and the report.
    pub name: String,
    /// Where it was defined (`file: luminaire 'name'`), for messages.
    pub origin: String,
    /// Photometric centre, scene units.
    pub position: DVec3,
    /// Columns: the luminaire's local x (C0 plane), y (C90), z (up; the axis is -z), in world
    /// coordinates.
    pub world_from_luminaire: DMat3,
    /// The shape of the distribution.
    pub distribution: Distribution,
    /// Multiplier of the distribution: point and spot lights, the intensity on the axis in
    /// candela; IES, the factor on the table (dimming, and a flux rescale).
    pub scale: f64,
    /// Relative colour, CIE Y = 1.
    pub color: DVec3,
}

/// What a radiometric or photometric run multiplies candela by to get its own intensity unit
/// (W/sr, or cd).
pub fn unit_scale(photometric: bool) -> f64 {
    if photometric {
        1.0
    } else {
        1.0 / LUMENS_PER_WATT
    }
}

/// `lums` with their scale in the run's intensity unit (W/sr, or cd with `photometric`):
/// what the solvers, the displays and the meter evaluate.
pub fn in_run_units(lums: &[Luminaire], photometric: bool) -> Vec<Luminaire> {
    let unit = unit_scale(photometric);
    lums.iter()
        .map(|l| Luminaire {
            scale: l.scale * unit,
            ..l.clone()
        })
        .collect()
}

/// CIE Y of a linear RGB colour (Rec. 709 primaries).
pub fn luminance(c: DVec3) -> f64 {
    DVec3::from(LUMINANCE_WEIGHTS).dot(c)
}

/// The luminaire frame for photometric axis `axis` (pointing away from the luminaire, toward
/// its nadir) turned by `rotation_deg` about it (see the module doc); None for a zero or
/// non-finite axis. The columns are right-handed (x = C0, y = C90 = z x x, z = up), so the
/// horizontal angle runs from C0 to C90 counter-clockwise seen from above, as in LM-63.
pub fn frame(axis: DVec3, rotation_deg: f64) -> Option<DMat3> {
    let down = axis.try_normalize()?;
    let z = -down;
    // C0 reference: world x across the axis, or world z when the axis is (nearly) along x.
    let reference = if down.x.abs() > 0.9 {
        DVec3::Z
    } else {
        DVec3::X
    };
    let x0 = (reference - z * reference.dot(z)).normalize();
    let y0 = z.cross(x0);
    // A positive turn about +z (up): C0 toward C90, counter-clockwise seen from above.
    let (s, c) = rotation_deg.to_radians().sin_cos();
    let x = x0 * c + y0 * s;
    let y = z.cross(x);
    Some(DMat3::from_cols(x, y, z))
}

impl Luminaire {
    /// The distribution's value toward the world direction `dir` (unit, from the luminaire),
    /// before the scale.
    fn shape(&self, dir: DVec3) -> f64 {
        match &self.distribution {
            Distribution::Isotropic => 1.0,
            Distribution::Spot {
                inner_deg,
                outer_deg,
            } => {
                let axis = -self.world_from_luminaire.z_axis;
                spot_falloff(axis.dot(dir), *inner_deg, *outer_deg)
            }
            Distribution::LinearSpot {
                inner_deg,
                outer_deg,
            } => {
                let axis = -self.world_from_luminaire.z_axis;
                linear_falloff(axis.dot(dir), *inner_deg, *outer_deg)
            }
            Distribution::Ies(p) => {
                let l = self.world_from_luminaire.transpose() * dir;
                let theta = (-l.z).clamp(-1.0, 1.0).acos();
                let mut phi = l.y.atan2(l.x);
                if phi < 0.0 {
                    phi += 2.0 * PI;
                }
                p.candela(theta, phi)
            }
        }
    }

    /// Luminous intensity toward the world direction `dir` (unit, from the luminaire), cd
    /// (the colour not applied).
    pub fn candela(&self, dir: DVec3) -> f64 {
        self.scale * self.shape(dir)
    }

    /// Total luminous flux, lm.
    pub fn flux_lm(&self) -> f64 {
        self.scale
            * match &self.distribution {
                Distribution::Isotropic => 4.0 * PI,
                Distribution::Spot {
                    inner_deg,
                    outer_deg,
                } => {
                    // 2 pi times the integral of the falloff over cos(theta): 1 on the inner
                    // cap, and the smoothstep, symmetric about its midpoint, gives half its
                    // interval.
                    let (ci, co) = (inner_deg.to_radians().cos(), outer_deg.to_radians().cos());
                    2.0 * PI * ((1.0 - ci) + 0.5 * (ci - co))
                }
                Distribution::LinearSpot {
                    inner_deg,
                    outer_deg,
                } => {
                    // 2 pi [(1 - cos ti) + integral of (to - t) / (to - ti) sin t dt over
                    // [ti, to]] = 2 pi [1 + (sin ti - sin to) / (to - ti)]; a hard edge in the
                    // limit (1 - cos ti).
                    let (ti, to) = (inner_deg.to_radians(), outer_deg.to_radians());
                    if to - ti < 1e-9 {
                        2.0 * PI * (1.0 - ti.cos())
                    } else {
                        2.0 * PI * (1.0 + (ti.sin() - to.sin()) / (to - ti))
                    }
                }
                Distribution::Ies(p) => p.flux(),
            }
    }

    /// Unoccluded illuminance at `x` on a surface with unit normal `n`, as RGB in candela
    /// units per square scene unit (times [`unit_scale`] for the run's unit), or None when the
    /// point faces away or gets nothing: I(direction) cos(theta) / d^2 times the colour.
    pub fn unoccluded(&self, x: DVec3, n: DVec3) -> Option<DVec3> {
        let w = x - self.position;
        let d2 = w.length_squared();
        if d2 <= 0.0 {
            return None;
        }
        let dir = w / d2.sqrt();
        let cos = -n.dot(dir);
        if cos <= 0.0 {
            return None;
        }
        let i = self.candela(dir);
        if i <= 0.0 {
            return None;
        }
        Some(self.color * (i * cos / d2))
    }

    /// Checks the values (the one boundary for luminaires built by hand; the file reader
    /// checks as it reads).
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::input(self.origin.clone(), m));
        if !self.position.is_finite() {
            return bad(format!("position {} is not finite", self.position));
        }
        let f = self.world_from_luminaire;
        let ortho = (f.transpose() * f - DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .all(|v| v.abs() < 1e-6);
        if !ortho || (f.determinant() - 1.0).abs() > 1e-6 {
            return bad("the luminaire frame is not a rotation (orthonormal, right-handed)".into());
        }
        if !(self.scale.is_finite() && self.scale >= 0.0) {
            return bad(format!(
                "intensity scale {} must be finite and non-negative",
                self.scale
            ));
        }
        if !(self.color.is_finite() && self.color.min_element() >= 0.0) {
            return bad(format!(
                "color {} must be finite and non-negative",
                self.color
            ));
        }
        // The peak intensity: the scale times the table's largest value (1 for the analytic
        // distributions) times the brightest channel.
        let table = match &self.distribution {
            Distribution::Ies(p) => p.max_candela(),
            _ => 1.0,
        };
        let peak = self.scale * table * self.color.max_element();
        if !(peak <= super::MAX_EMISSION) {
            let of = match &self.distribution {
                Distribution::Ies(_) => format!(
                    " (scale {:e} x the table's largest value {table:e} cd)",
                    self.scale
                ),
                _ => String::new(),
            };
            return bad(format!(
                "peak intensity {peak:e} cd{of} is above the {:e} this program accepts; check the intensity, lumens or candela values and their units",
                super::MAX_EMISSION
            ));
        }
        if let Distribution::Spot {
            inner_deg,
            outer_deg,
        }
        | Distribution::LinearSpot {
            inner_deg,
            outer_deg,
        } = self.distribution
        {
            if !(inner_deg.is_finite()
                && outer_deg.is_finite()
                && 0.0 <= inner_deg
                && inner_deg <= outer_deg
                && outer_deg <= 180.0)
            {
                return bad(format!(
                    "spot angles inner {inner_deg} and outer {outer_deg} degrees: they must satisfy 0 <= inner <= outer <= 180"
                ));
            }
        }
        Ok(())
    }
}

/// A spot's falloff at cos(theta) = `c` from its axis.
fn spot_falloff(c: f64, inner_deg: f64, outer_deg: f64) -> f64 {
    let (ci, co) = (inner_deg.to_radians().cos(), outer_deg.to_radians().cos());
    if c >= ci {
        1.0
    } else if c <= co {
        0.0
    } else {
        let t = (c - co) / (ci - co);
        t * t * (3.0 - 2.0 * t)
    }
}

/// A linear spot's falloff at cos(theta) = `c` from its axis: 1 inside the inner cone, then
/// linear in the angle down to 0 at the outer one.
fn linear_falloff(c: f64, inner_deg: f64, outer_deg: f64) -> f64 {
    let t = c.clamp(-1.0, 1.0).acos().to_degrees();
    if t <= inner_deg {
        1.0
    } else if t >= outer_deg {
        0.0
    } else {
        (outer_deg - t) / (outer_deg - inner_deg)
    }
}

/// One entry of a luminaire file, as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLuminaire {
    name: Option<String>,
    #[serde(rename = "type")]
    kind: Option<String>,
    position: [f64; 3],
    direction: Option<[f64; 3]>,
    aim: Option<[f64; 3]>,
    #[serde(default)]
    rotation: f64,
    intensity: Option<f64>,
    lumens: Option<f64>,
    dimming: Option<f64>,
    color: Option<[f64; 3]>,
    inner_angle: Option<f64>,
    outer_angle: Option<f64>,
    falloff: Option<String>,
    file: Option<String>,
}

const FORMAT: &str = "a luminaire file is a JSON list (or {\"luminaires\": [...]}) of {\"name\": \"...\", \"type\": \"point\"|\"spot\"|\"ies\", \"position\": [x,y,z], \"direction\": [x,y,z] or \"aim\": [x,y,z], \"rotation\": deg, \"intensity\": cd or \"lumens\": lm, \"dimming\": f, \"color\": [r,g,b], \"inner_angle\"/\"outer_angle\": deg and \"falloff\": \"smooth\"|\"linear\" (spot), \"file\": \"x.ies\" (ies)}";

/// The luminaire file (JSON) that reads back as `lums` ([`parse_json`]): what `radiosity
/// scene` writes beside the OBJ, so that a scene's lights travel with it. IES files are named
/// by their absolute paths; an IES luminaire's scale is written as its `dimming`.
pub fn to_json(lums: &[Luminaire]) -> String {
    let entries: Vec<serde_json::Value> = lums
        .iter()
        .map(|l| {
            let f = l.world_from_luminaire;
            let axis = -f.z_axis;
            // The rotation that `frame` turns C0 by from its reference.
            let f0 = frame(axis, 0.0).unwrap_or(f);
            let rotation = f
                .x_axis
                .dot(f0.y_axis)
                .atan2(f.x_axis.dot(f0.x_axis))
                .to_degrees();
            let mut e = serde_json::json!({
                "name": l.name,
                "position": l.position.to_array(),
                "direction": axis.to_array(),
                "rotation": rotation,
                "color": l.color.to_array(),
            });
            match &l.distribution {
                Distribution::Isotropic => {
                    e["type"] = "point".into();
                    e["intensity"] = l.scale.into();
                }
                Distribution::Spot {
                    inner_deg,
                    outer_deg,
                } => {
                    e["type"] = "spot".into();
                    e["intensity"] = l.scale.into();
                    e["inner_angle"] = (*inner_deg).into();
                    e["outer_angle"] = (*outer_deg).into();
                }
                Distribution::LinearSpot {
                    inner_deg,
                    outer_deg,
                } => {
                    e["type"] = "spot".into();
                    e["falloff"] = "linear".into();
                    e["intensity"] = l.scale.into();
                    e["inner_angle"] = (*inner_deg).into();
                    e["outer_angle"] = (*outer_deg).into();
                }
                Distribution::Ies(p) => {
                    let path = Path::new(&p.path);
                    let abs = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
                    e["type"] = "ies".into();
                    e["file"] = abs.display().to_string().into();
                    e["dimming"] = l.scale.into();
                }
            }
            e
        })
        .collect();
    serde_json::to_string_pretty(&serde_json::json!({ "luminaires": entries })).unwrap_or_default()
}

/// Reads a luminaire file (JSON; IES files named in it are read relative to its folder).
pub fn read_json(path: &Path) -> Result<Vec<Luminaire>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_json(&text, path)
}

/// Parses luminaire JSON `text`; `path` names it in messages and anchors relative IES paths.
pub fn parse_json(text: &str, path: &Path) -> Result<Vec<Luminaire>> {
    let loc = path.display().to_string();
    // A list of entries, or {"luminaires": [...]}: read as JSON values first, so that a
    // syntax error names its line and an entry's error names the entry.
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| Error::input(format!("{loc}:{}", e.line()), format!("{e}; {FORMAT}")))?;
    let list = match value {
        serde_json::Value::Array(l) => l,
        serde_json::Value::Object(mut m) if m.len() == 1 && m.contains_key("luminaires") => {
            match m.remove("luminaires") {
                Some(serde_json::Value::Array(l)) => l,
                _ => {
                    return Err(Error::input(
                        loc,
                        format!("`luminaires` is not a list; {FORMAT}"),
                    ))
                }
            }
        }
        _ => return Err(Error::input(loc, FORMAT)),
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    list.into_iter()
        .enumerate()
        .map(|(k, v)| {
            let name = v.get("name").and_then(|n| n.as_str()).map(str::to_string);
            let r: RawLuminaire = serde_json::from_value(v).map_err(|e| {
                Error::input(
                    format!(
                        "{loc}: luminaire '{}' (entry {})",
                        name.unwrap_or_else(|| format!("luminaire {}", k + 1)),
                        k + 1
                    ),
                    format!("{e}; {FORMAT}"),
                )
            })?;
            build(r, k, &loc, dir)
        })
        .collect()
}

fn build(r: RawLuminaire, k: usize, loc: &str, dir: &Path) -> Result<Luminaire> {
    let name = r
        .name
        .clone()
        .unwrap_or_else(|| format!("luminaire {}", k + 1));
    let origin = format!("{loc}: luminaire '{name}' (entry {})", k + 1);
    let bad = |m: String| Error::input(origin.clone(), m);
    let finite = |what: &str, v: &[f64]| {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(bad(format!("`{what}` must be finite numbers")))
        }
    };
    finite("position", &r.position)?;
    finite("rotation", &[r.rotation])?;
    let position = DVec3::from(r.position);
    let axis = match (r.direction, r.aim) {
        (Some(_), Some(_)) => {
            return Err(bad("give `direction` or `aim`, not both".into()));
        }
        (Some(d), None) => {
            finite("direction", &d)?;
            DVec3::from(d)
        }
        (None, Some(a)) => {
            finite("aim", &a)?;
            DVec3::from(a) - position
        }
        // Straight down in y-up scenes (OBJ, glTF).
        (None, None) => DVec3::NEG_Y,
    };
    let world_from_luminaire = frame(axis, r.rotation).ok_or_else(|| {
        bad("the axis has zero length (`direction` is zero, or `aim` is the position)".into())
    })?;
    let kind = match (r.kind.as_deref(), &r.file) {
        (Some(k), _) => k.to_string(),
        (None, Some(_)) => "ies".into(),
        (None, None) => "point".into(),
    };
    let dimming = r.dimming.unwrap_or(1.0);
    if !(dimming.is_finite() && dimming >= 0.0) {
        return Err(bad(format!(
            "`dimming` is {dimming}; it must be a finite factor >= 0 (1 = full output)"
        )));
    }
    let color = match r.color {
        Some(c) => {
            finite("color", &c)?;
            let c = DVec3::from(c);
            let y = luminance(c);
            if c.min_element() < 0.0 || y <= 0.0 {
                return Err(bad(format!(
                    "`color` {c} must be non-negative with a positive luminance"
                )));
            }
            c / y
        }
        None => DVec3::ONE,
    };
    let positive = |what: &str, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(bad(format!(
                "`{what}` is {v}; it must be a finite value >= 0"
            )))
        }
    };
    let mut lum = Luminaire {
        name: name.clone(),
        origin: origin.clone(),
        position,
        world_from_luminaire,
        distribution: Distribution::Isotropic,
        scale: 1.0,
        color,
    };
    match kind.as_str() {
        "point" | "spot" => {
            if r.file.is_some() {
                return Err(bad(format!(
                    "a {kind} light has no `file`; use \"type\": \"ies\" for a photometric file"
                )));
            }
            if kind == "spot" {
                let outer = r.outer_angle.ok_or_else(|| {
                    bad("a spot light needs `outer_angle` (half-angle of its cone, degrees)".into())
                })?;
                let inner = r.inner_angle.unwrap_or(outer);
                lum.distribution = match r.falloff.as_deref() {
                    None | Some("smooth") => Distribution::Spot {
                        inner_deg: inner,
                        outer_deg: outer,
                    },
                    Some("linear") => Distribution::LinearSpot {
                        inner_deg: inner,
                        outer_deg: outer,
                    },
                    Some(other) => {
                        return Err(bad(format!(
                            "unknown `falloff` '{other}'; expected \"smooth\" (a smoothstep in cos(theta), the default) or \"linear\" (in the angle, as Mitsuba's spot)"
                        )))
                    }
                };
            } else if r.inner_angle.is_some() || r.outer_angle.is_some() || r.falloff.is_some() {
                return Err(bad(
                    "a point light has no cone angles; use \"type\": \"spot\"".into(),
                ));
            }
            lum.scale = match (r.intensity, r.lumens) {
                (Some(i), None) => positive("intensity", i)?,
                (None, Some(l)) => {
                    let l = positive("lumens", l)?;
                    lum.scale = 1.0;
                    // Validate the angles before dividing by the unit flux.
                    lum.validate()?;
                    let unit = lum.flux_lm();
                    if unit <= 0.0 {
                        return Err(bad(
                            "the spot's cone is empty (outer_angle 0): it emits no flux to scale"
                                .into(),
                        ));
                    }
                    l / unit
                }
                _ => {
                    return Err(bad(format!(
                        "a {kind} light needs exactly one of `intensity` (candela) and `lumens`"
                    )))
                }
            };
        }
        "ies" => {
            let file = r.file.as_ref().ok_or_else(|| {
                bad("an ies luminaire needs `file` (an IES LM-63 .ies file)".into())
            })?;
            if r.intensity.is_some() || r.inner_angle.is_some() || r.outer_angle.is_some() {
                return Err(bad(
                    "an ies luminaire takes its intensities from its file: `intensity` and the cone angles do not apply (`lumens` rescales the file, `dimming` dims it)".into(),
                ));
            }
            let p = dir.join(file);
            let photometry = Photometry::read(&p)
                .map_err(|e| bad(format!("its IES file cannot be used: {e}")))?;
            let table_flux = photometry.flux();
            lum.scale = match r.lumens {
                Some(l) => {
                    let l = positive("lumens", l)?;
                    if table_flux <= 0.0 {
                        return Err(bad(format!(
                            "{}: the file's table emits no flux, so it cannot be scaled to `lumens`",
                            p.display()
                        )));
                    }
                    l / table_flux
                }
                None => 1.0,
            };
            lum.distribution = Distribution::Ies(Box::new(photometry));
        }
        other => {
            return Err(bad(format!(
                "unknown luminaire type '{other}'; expected \"point\", \"spot\" or \"ies\""
            )))
        }
    }
    lum.scale *= dimming;
    lum.validate()?;
    Ok(lum)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(i: f64) -> Luminaire {
        Luminaire {
            name: "p".into(),
            origin: "test".into(),
            position: DVec3::new(0.0, 3.0, 0.0),
            world_from_luminaire: frame(DVec3::NEG_Y, 0.0).unwrap(),
            distribution: Distribution::Isotropic,
            scale: i,
            color: DVec3::ONE,
        }
    }

    #[test]
    fn inverse_square_cosine_law() {
        let l = point(1000.0);
        // Straight below at 3 m: 1000 / 9 lux.
        let e = l.unoccluded(DVec3::ZERO, DVec3::Y).unwrap();
        assert!((e.y - 1000.0 / 9.0).abs() < 1e-9);
        // 4 m to the side: d = 5, cos = 3/5.
        let e = l.unoccluded(DVec3::new(4.0, 0.0, 0.0), DVec3::Y).unwrap();
        assert!((e.x - 1000.0 * 0.6 / 25.0).abs() < 1e-9);
        // Facing away.
        assert!(l.unoccluded(DVec3::ZERO, DVec3::NEG_Y).is_none());
        assert!((l.flux_lm() - 4000.0 * PI).abs() < 1e-6);
    }

    #[test]
    fn spot_cone_and_flux() {
        let mut l = point(100.0);
        l.distribution = Distribution::Spot {
            inner_deg: 20.0,
            outer_deg: 40.0,
        };
        let at = |deg: f64| {
            let t = f64::to_radians(deg);
            l.candela(DVec3::new(t.sin(), -t.cos(), 0.0))
        };
        assert_eq!(at(0.0), 100.0);
        assert_eq!(at(19.9), 100.0);
        assert_eq!(at(40.1), 0.0);
        let mid = at(30.0);
        assert!(mid > 0.0 && mid < 100.0);
        // The flux against a midpoint quadrature over theta.
        let n = 200_000;
        let mut sum = 0.0;
        for k in 0..n {
            let t = (k as f64 + 0.5) / n as f64 * PI;
            sum += spot_falloff(t.cos(), 20.0, 40.0) * t.sin() * (PI / n as f64);
        }
        let numeric = 100.0 * 2.0 * PI * sum;
        assert!((l.flux_lm() - numeric).abs() < 1e-6 * numeric);
    }

    #[test]
    fn linear_spot_falloff_and_flux() {
        let mut l = point(100.0);
        l.distribution = Distribution::LinearSpot {
            inner_deg: 15.0,
            outer_deg: 35.0,
        };
        let at = |deg: f64| {
            let t = f64::to_radians(deg);
            l.candela(DVec3::new(t.sin(), -t.cos(), 0.0))
        };
        assert_eq!(at(10.0), 100.0);
        assert!((at(25.0) - 50.0).abs() < 1e-9, "{}", at(25.0));
        assert_eq!(at(36.0), 0.0);
        let n = 200_000;
        let mut sum = 0.0;
        for k in 0..n {
            let t = (k as f64 + 0.5) / n as f64 * PI;
            sum += linear_falloff(t.cos(), 15.0, 35.0) * t.sin() * (PI / n as f64);
        }
        let numeric = 100.0 * 2.0 * PI * sum;
        assert!(
            (l.flux_lm() - numeric).abs() < 1e-6 * numeric,
            "{} {numeric}",
            l.flux_lm()
        );
    }

    #[test]
    fn frame_axes() {
        let f = frame(DVec3::NEG_Y, 0.0).unwrap();
        assert!((f.x_axis - DVec3::X).length() < 1e-12);
        assert!((f.z_axis - DVec3::Y).length() < 1e-12);
        let f = frame(DVec3::NEG_Y, 90.0).unwrap();
        // C0 turned a quarter toward C90 (about +y, counter-clockwise from above): x -> -z.
        assert!((f.x_axis - DVec3::NEG_Z).length() < 1e-12, "{}", f.x_axis);
        assert!((f.determinant() - 1.0).abs() < 1e-12);
        let f = frame(DVec3::X, 0.0).unwrap();
        assert!((f.z_axis + DVec3::X).length() < 1e-12);
        assert!(frame(DVec3::ZERO, 0.0).is_none());
    }

    #[test]
    fn luminaire_files_round_trip() {
        let mut spot = point(250.0);
        spot.name = "spot".into();
        spot.world_from_luminaire = frame(DVec3::new(1.0, -2.0, 0.5), 33.0).unwrap();
        spot.distribution = Distribution::Spot {
            inner_deg: 12.0,
            outer_deg: 31.0,
        };
        spot.color = DVec3::new(1.0, 0.8, 0.6) / luminance(DVec3::new(1.0, 0.8, 0.6));
        let mut linear = spot.clone();
        linear.name = "linear".into();
        linear.distribution = Distribution::LinearSpot {
            inner_deg: 5.0,
            outer_deg: 20.0,
        };
        let lums = vec![point(80.0), spot, linear];
        let back = parse_json(&to_json(&lums), Path::new("/x/lights.json")).unwrap();
        assert_eq!(back.len(), 3);
        for (a, b) in lums.iter().zip(&back) {
            assert_eq!(a.name, b.name);
            assert!((a.position - b.position).length() < 1e-12);
            assert!((a.color - b.color).length() < 1e-12);
            let f = a.world_from_luminaire - b.world_from_luminaire;
            assert!(f.to_cols_array().iter().all(|v| v.abs() < 1e-9), "{f}");
            for k in 0..50 {
                let t = k as f64 * 0.37;
                let d =
                    DVec3::new(t.sin() * t.cos(), -(t * 0.7).cos(), (t * 1.3).sin()).normalize();
                assert!((a.candela(d) - b.candela(d)).abs() < 1e-9 * a.scale);
            }
        }
    }

    #[test]
    fn json_errors_name_the_entry() {
        let p = Path::new("/nowhere/lights.json");
        let ok = parse_json(
            r#"[{"name": "a", "position": [0, 3, 0], "lumens": 1000, "color": [1, 0.5, 0.25]}]"#,
            p,
        )
        .unwrap();
        assert!((ok[0].flux_lm() - 1000.0).abs() < 1e-9);
        let linear = parse_json(
            r#"[{"type": "spot", "position": [0, 3, 0], "intensity": 1, "inner_angle": 10, "outer_angle": 30, "falloff": "linear"}]"#,
            p,
        )
        .unwrap();
        assert!(matches!(
            linear[0].distribution,
            Distribution::LinearSpot { .. }
        ));
        assert!((luminance(ok[0].color) - 1.0).abs() < 1e-12);
        for (text, needle) in [
            (r#"[{"position": [0, 3, 0]}]"#, "exactly one of"),
            (r#"[{"position": [0, 3, 0], "intensity": -1}]"#, "intensity"),
            (
                r#"[{"position": [0, 3, 0], "intensity": 1e300}]"#,
                "peak intensity 1e300 cd is above",
            ),
            (
                r#"[{"name": "p", "position": [0, 3, 0], "lumens": 1e100}]"#,
                "luminaire 'p' (entry 1): peak intensity",
            ),
            (
                r#"[{"position": [0, 3, 0], "intensity": 1, "intensty": 2}]"#,
                "unknown field",
            ),
            (
                r#"[{"type": "spot", "position": [0, 3, 0], "intensity": 1}]"#,
                "outer_angle",
            ),
            (
                r#"[{"type": "spot", "position": [0, 3, 0], "intensity": 1, "inner_angle": 50, "outer_angle": 40}]"#,
                "inner <= outer",
            ),
            (
                r#"[{"position": [0, 3, 0], "aim": [0, 3, 0], "intensity": 1}]"#,
                "zero length",
            ),
            (
                r#"[{"type": "ies", "position": [0, 3, 0]}]"#,
                "needs `file`",
            ),
            (
                r#"[{"type": "ies", "position": [0, 3, 0], "file": "missing.ies"}]"#,
                "missing.ies",
            ),
            (
                r#"[{"type": "laser", "position": [0, 3, 0], "intensity": 1}]"#,
                "unknown luminaire type",
            ),
            (r#"{"lights": []}"#, "luminaire file"),
            (
                r#"[{"type": "spot", "position": [0, 3, 0], "intensity": 1, "outer_angle": 30, "falloff": "cubic"}]"#,
                "unknown `falloff` 'cubic'",
            ),
            (
                r#"[{"position": [0, 3, 0], "intensity": 1, "falloff": "linear"}]"#,
                "no cone angles",
            ),
        ] {
            let e = parse_json(text, p).unwrap_err().to_string();
            assert!(e.contains(needle), "{text}: {e}");
            assert!(e.contains("lights.json"), "{text}: {e}");
        }
    }
}
