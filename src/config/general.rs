//! The text forms of the general-chain parts, one parser each, shared by the flags and
//! the run and sweep files: kicks `GRAIN:V[,GRAIN:V...]`, impurity blocks
//! `DEPTH:COUNT:MASS`, drives `END:KIND:SHAPE:PARAMS` and the profile and drive-sample
//! CSV files. Errors name the parameter and show the form expected.

use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use crate::config::{Axis, Source};
use crate::error::{Error, Result};
use crate::model::general::{DisorderLaw, DisorderOf, Listed};
use crate::model::{DampingLaw, Drive, DriveKind, End, Impurities, Kick, Signal};

/// The `[general]` section of run and sweep files: the general-chain parts, in the
/// flags' forms. Numbers are axes in run files and single values in sweep files.
///
/// ```toml
/// [general]
/// kick = ["200:-1"]                  # further kicks GRAIN:V (the first is the impulse)
/// impurity_block = ["300:3:5"]       # further blocks DEPTH:COUNT:MASS
/// taper = 0.01                       # also decoration, disorder, disorder_seed,
/// precompression = [0, 10]           #   precompression, damping, drag
/// damping_law = "hertz"              # or "linear"; disorder_of, disorder_law likewise
/// profile = ["beads.csv"]            # grain,radius[,mass] files, relative to this file
/// drive = "bottom:displacement:sine:1e-3:2"
/// ```
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneralSection {
    /// Further kicks beside the impulse (files keep `impulse` as the first kick, unlike
    /// `--kick`, which replaces it).
    pub kick: Option<Spanned<Vec<String>>>,
    pub impurity_block: Option<Spanned<Vec<String>>>,
    pub taper: Option<Spanned<Axis>>,
    pub decoration: Option<Spanned<Axis>>,
    pub disorder: Option<Spanned<Axis>>,
    pub disorder_seed: Option<Spanned<Axis>>,
    pub disorder_of: Option<Spanned<String>>,
    pub disorder_law: Option<Spanned<String>>,
    pub profile: Option<Spanned<Vec<String>>>,
    pub precompression: Option<Spanned<Axis>>,
    pub damping: Option<Spanned<Axis>>,
    pub damping_law: Option<Spanned<String>>,
    pub drag: Option<Spanned<Axis>>,
    pub drive: Option<Spanned<String>>,
}

/// A `[general]` section read and checked: what was given, nothing else.
#[derive(Clone, Debug, Default)]
pub struct General {
    pub kicks: Option<Vec<Kick>>,
    pub blocks: Option<Vec<Impurities>>,
    /// `(key, values)` of the numeric axes given.
    pub axes: Vec<(&'static str, Vec<f64>, std::ops::Range<usize>)>,
    pub disorder_of: Option<DisorderOf>,
    pub disorder_law: Option<DisorderLaw>,
    pub damping_law: Option<DampingLaw>,
    pub profile: Option<Vec<Listed>>,
    pub drive: Option<Drive>,
}

/// `Ok` or the error placed at `span` of the file.
fn at<T>(src: &Source, key: &str, span: std::ops::Range<usize>, r: Result<T>) -> Result<T> {
    r.or_else(|e| src.err(key, span, e))
}

fn name<T: Copy>(
    src: &Source,
    key: &str,
    v: &Option<Spanned<String>>,
    names: &[(&str, T)],
) -> Result<Option<T>> {
    let Some(v) = v else { return Ok(None) };
    match names.iter().find(|(n, _)| n == v.get_ref()) {
        Some((_, x)) => Ok(Some(*x)),
        None => {
            let all: Vec<&str> = names.iter().map(|(n, _)| *n).collect();
            src.err(key, v.span(), format!("{:?}: use one of {}", v.get_ref(), all.join(", ")))
        }
    }
}

impl General {
    /// The single value of each axis given (sweep files: the sweep's own axes are the
    /// impurity's), or an error at the axis that lists more.
    pub(crate) fn single_values(&self, src: &Source) -> Result<Vec<(&'static str, f64)>> {
        self.axes
            .iter()
            .map(|(key, values, span)| match values[..] {
                [x] => Ok((*key, x)),
                _ => src.err(
                    key,
                    span.clone(),
                    "a sweep file takes one value here (the sweep's axes are in [sweep]); use a run file to vary it",
                ),
            })
            .collect()
    }

    /// Sets the spec's single-valued parts (kicks, blocks, laws, drive).
    pub(crate) fn apply_base(&self, base: &mut crate::model::ChainSpec) {
        if let Some(k) = &self.kicks {
            base.kicks = k.clone();
        }
        if let Some(b) = &self.blocks {
            base.blocks = b.clone();
        }
        if let Some(x) = self.disorder_of {
            base.profile.disorder.of = x;
        }
        if let Some(x) = self.disorder_law {
            base.profile.disorder.law = x;
        }
        if let Some(x) = self.damping_law {
            base.damping.law = x;
        }
        if let Some(d) = &self.drive {
            base.drive = Some(d.clone());
        }
    }
}

impl GeneralSection {
    /// Reads the section of the file `src`; relative paths are relative to `dir`.
    pub(crate) fn read(&self, src: &Source, dir: &Path) -> Result<General> {
        let mut g = General::default();
        if let Some(k) = &self.kick {
            let kicks: Result<Vec<Vec<Kick>>> = k.get_ref().iter().map(|t| parse_kicks(t)).collect();
            g.kicks = Some(at(src, "kick", k.span(), kicks)?.concat());
        }
        if let Some(b) = &self.impurity_block {
            let blocks: Result<Vec<Impurities>> = b.get_ref().iter().map(|t| parse_block(t)).collect();
            g.blocks = Some(at(src, "impurity_block", b.span(), blocks)?);
        }
        let axes: [(&'static str, &Option<Spanned<Axis>>); 7] = [
            ("taper", &self.taper),
            ("decoration", &self.decoration),
            ("disorder", &self.disorder),
            ("disorder_seed", &self.disorder_seed),
            ("precompression", &self.precompression),
            ("damping", &self.damping),
            ("drag", &self.drag),
        ];
        for (key, axis) in axes {
            if let Some((values, span)) = src.axis(key, axis)? {
                if key == "disorder_seed" {
                    if let Some(bad) =
                        values.iter().find(|&&x| !(x.fract() == 0.0 && x >= 0.0 && x <= u64::MAX as f64))
                    {
                        return src.err(key, span, format!("{bad}: seeds are whole numbers >= 0"));
                    }
                }
                g.axes.push((key, values, span));
            }
        }
        g.disorder_of = name(
            src,
            "disorder_of",
            &self.disorder_of,
            &[("mass", DisorderOf::Mass), ("radius", DisorderOf::Radius)],
        )?;
        g.disorder_law = name(
            src,
            "disorder_law",
            &self.disorder_law,
            &[("uniform", DisorderLaw::Uniform), ("lognormal", DisorderLaw::Lognormal)],
        )?;
        g.damping_law = name(
            src,
            "damping_law",
            &self.damping_law,
            &[("hertz", DampingLaw::Hertz), ("linear", DampingLaw::Linear)],
        )?;
        if let Some(p) = &self.profile {
            let files: Result<Vec<Listed>> = p.get_ref().iter().map(|f| read_profile(&dir.join(f))).collect();
            g.profile = Some(at(src, "profile", p.span(), files)?);
        }
        if let Some(d) = &self.drive {
            g.drive = Some(at(src, "drive", d.span(), parse_drive(d.get_ref(), dir))?);
        }
        Ok(g)
    }
}

fn number<T: std::str::FromStr>(key: &str, text: &str, what: &str, form: &str) -> Result<T> {
    text.trim()
        .parse()
        .map_err(|_| Error::invalid(key, format!("{text:?} is not {what}; the form is {form}")))
}

/// `GRAIN:V` items, comma-separated (`1:1,200:-1`).
pub fn parse_kicks(text: &str) -> Result<Vec<Kick>> {
    const FORM: &str = "GRAIN:V, e.g. --kick 1:1,200:-1";
    text.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|item| {
            let (g, v) = item.split_once(':').ok_or_else(|| {
                Error::invalid("kick", format!("{item:?} is not GRAIN:V; the form is {FORM}"))
            })?;
            let kick = Kick {
                grain: number("kick", g, "a grain number", FORM)?,
                velocity: number("kick", v, "a velocity", FORM)?,
            };
            if kick.grain == 0 {
                return Err(Error::invalid(
                    "kick",
                    format!("{item:?}: grains are numbered from 1 (the top)"),
                ));
            }
            if !kick.velocity.is_finite() {
                return Err(Error::invalid(
                    "kick",
                    format!("{item:?}: the velocity must be a finite number; the form is {FORM}"),
                ));
            }
            Ok(kick)
        })
        .collect()
}

/// `DEPTH:COUNT:MASS`.
pub fn parse_block(text: &str) -> Result<Impurities> {
    const FORM: &str = "DEPTH:COUNT:MASS, e.g. --impurity-block 300:3:5 (three grains of mass 5 around 300)";
    let parts: Vec<&str> = text.split(':').collect();
    let [depth, count, mass] = parts[..] else {
        return Err(Error::invalid("impurity-block", format!("{text:?} is not {FORM}")));
    };
    Ok(Impurities {
        depth: number("impurity-block", depth, "a grain number", FORM)?,
        count: number("impurity-block", count, "a number of grains", FORM)?,
        mass: number("impurity-block", mass, "a mass", FORM)?,
    })
}

/// `END:KIND:SHAPE:PARAMS`: `bottom:displacement:sine:AMPLITUDE:FREQUENCY`,
/// `top:force:gaussian:AMPLITUDE:CENTER:WIDTH`, `top:force:half-sine:AMPLITUDE:DURATION`,
/// `bottom:displacement:file:PATH` (a CSV `t,value`, relative to `base`).
pub fn parse_drive(text: &str, base: &Path) -> Result<Drive> {
    const FORM: &str = "END:KIND:SHAPE:PARAMS with END top|bottom, KIND displacement|force and SHAPE \
                        sine:AMPLITUDE:FREQUENCY, gaussian:AMPLITUDE:CENTER:WIDTH, half-sine:AMPLITUDE:DURATION \
                        or file:PATH, e.g. --drive bottom:displacement:sine:1e-3:2";
    let bad = || Error::invalid("drive", format!("{text:?} is not {FORM}"));
    let mut parts = text.splitn(4, ':');
    let (Some(end), Some(kind), Some(shape)) = (parts.next(), parts.next(), parts.next()) else {
        return Err(bad());
    };
    let rest = parts.next().unwrap_or("");
    let end = match end {
        "top" => End::Top,
        "bottom" => End::Bottom,
        _ => return Err(bad()),
    };
    let kind = match kind {
        "displacement" => DriveKind::Displacement,
        "force" => DriveKind::Force,
        _ => return Err(bad()),
    };
    let values =
        || -> Result<Vec<f64>> { rest.split(':').map(|x| number("drive", x, "a number", FORM)).collect() };
    let signal = match (shape, values()) {
        ("sine", Ok(v)) if v.len() == 2 => Signal::Sine { amplitude: v[0], frequency: v[1] },
        ("gaussian", Ok(v)) if v.len() == 3 => {
            Signal::Gaussian { amplitude: v[0], center: v[1], width: v[2] }
        }
        ("half-sine", Ok(v)) if v.len() == 2 => Signal::HalfSine { amplitude: v[0], duration: v[1] },
        ("file", _) if !rest.is_empty() => read_drive_samples(&base.join(rest))?,
        (_, Err(e)) if ["sine", "gaussian", "half-sine"].contains(&shape) => return Err(e),
        _ => return Err(bad()),
    };
    let drive = Drive { end, kind, signal };
    drive.signal.validate()?;
    Ok(drive)
}

/// The rows of a CSV file with a header, each a list of numbers, or an error naming
/// `key`, the file, the row and the cell.
fn read_numbers(key: &str, path: &Path, header: &[&str], optional: usize) -> Result<Vec<Vec<f64>>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::invalid(key, format!("cannot read {}: {e}; check the path", path.display())))?;
    let mut reader =
        csv::ReaderBuilder::new().trim(csv::Trim::All).flexible(true).from_reader(text.as_bytes());
    let found: Vec<String> = reader
        .headers()
        .map_err(|e| Error::invalid(key, format!("{}: {e}", path.display())))?
        .iter()
        .map(str::to_string)
        .collect();
    let need = header.len() - optional;
    if found.len() < need || found.len() > header.len() || found.iter().zip(header).any(|(a, b)| a != b) {
        return Err(Error::invalid(
            key,
            format!(
                "{}: the header is {:?}; it must be {}",
                path.display(),
                found.join(","),
                header.join(",")
            ),
        ));
    }
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(|e| Error::invalid(key, format!("{}: {e}", path.display())))?;
        if record.len() != found.len() {
            return Err(Error::invalid(
                key,
                format!(
                    "{}: row {} has {} cells, the header {}",
                    path.display(),
                    i + 2,
                    record.len(),
                    found.len()
                ),
            ));
        }
        let row = record
            .iter()
            .zip(&found)
            .map(|(cell, column)| {
                cell.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                    Error::invalid(
                        key,
                        format!(
                            "{}: row {}, column {column}: {cell:?} is not a finite number",
                            path.display(),
                            i + 2
                        ),
                    )
                })
            })
            .collect::<Result<Vec<f64>>>()?;
        rows.push(row);
    }
    Ok(rows)
}

/// A profile file: CSV `grain,radius[,mass]`, one row per grain 1..N in any order; radii
/// in length units (the diameter's).
pub fn read_profile(path: &Path) -> Result<Listed> {
    let rows = read_numbers("profile", path, &["grain", "radius", "mass"], 1)?;
    let n = rows.len();
    if n < 2 {
        return Err(Error::invalid(
            "profile",
            format!("{}: a chain needs at least 2 grains", path.display()),
        ));
    }
    let mut radius = vec![f64::NAN; n];
    let mut mass = vec![f64::NAN; n];
    for row in &rows {
        let g = row[0];
        if g.fract() != 0.0 || g < 1.0 || g > n as f64 {
            return Err(Error::invalid(
                "profile",
                format!("{}: grain {g} is not one of 1..{n} (one row per grain)", path.display()),
            ));
        }
        let j = g as usize - 1;
        if !radius[j].is_nan() {
            return Err(Error::invalid("profile", format!("{}: grain {g} is given twice", path.display())));
        }
        radius[j] = row[1];
        if let Some(&m) = row.get(2) {
            mass[j] = m;
        }
    }
    let mass = if rows[0].len() == 3 { mass } else { Vec::new() };
    let source = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf()).display().to_string();
    Ok(Listed { source, radius, mass })
}

/// A drive file: CSV `t,value`, times increasing.
pub fn read_drive_samples(path: &Path) -> Result<Signal> {
    let rows = read_numbers("drive", path, &["t", "value"], 0)?;
    let signal = Signal::Samples {
        source: path.display().to_string(),
        t: rows.iter().map(|r| r[0]).collect(),
        value: rows.iter().map(|r| r[1]).collect(),
    };
    signal.validate()?;
    Ok(signal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kicks_blocks_and_drives_parse_and_bad_ones_name_the_flag() {
        assert_eq!(
            parse_kicks("1:1,200:-1").unwrap(),
            vec![Kick { grain: 1, velocity: 1.0 }, Kick { grain: 200, velocity: -1.0 }]
        );
        assert!(parse_kicks("1=1").unwrap_err().to_string().contains("kick"));
        assert_eq!(parse_block("300:3:5").unwrap(), Impurities { depth: 300, count: 3, mass: 5.0 });
        assert!(parse_block("300:3").unwrap_err().to_string().contains("impurity-block"));
        let d = parse_drive("bottom:displacement:sine:1e-3:2", Path::new(".")).unwrap();
        assert_eq!(d.signal, Signal::Sine { amplitude: 1e-3, frequency: 2.0 });
        for bad in ["side:force:sine:1:1", "top:force:sine:1", "top:push:sine:1:1", "top:force:sine:x:1"] {
            assert!(parse_drive(bad, Path::new(".")).unwrap_err().to_string().contains("drive"), "{bad}");
        }
    }
}
