//! Extended XYZ with a cell column: per frame a line with the particle count, a comment line of
//! `key=value` pairs (values with spaces in double quotes), then one line per particle.
//!
//! The comment's `Properties=name:type:count:…` names the columns (default
//! `species:S:1:pos:R:3:cell:I:1`, i.e. plain `name x y z cell` lines): `pos:R:3` the positions,
//! an integer `cell` (or `mol`, `molecule`) column the cell of each particle, optionally an
//! integer `id` (else the particles are numbered 1, 2, … in file order) and an integer `type`
//! (or `aggregate`) column; other columns are skipped. `Lattice="ax ay az bx by bz cx cy cz"`
//! gives the box (orthorhombic only), from `Origin="x y z"` (default 0), periodic on the axes
//! `pbc="T T F"` says (default all, with a lattice); `step=` (or `Timestep=`) the step, else the
//! frame's index; `Time=` the time. Keys are matched without regard to case.

use std::io::BufRead;

use super::ReadError;
use super::cells::{
    BoxBounds, CellFrame, CellFrameReader, Lines, ParticleRecord, Role, fill_sorted, line_error,
    parse_label, parse_number,
};

/// The columns when the comment has no `Properties=`.
const DEFAULT_PROPERTIES: &str = "species:S:1:pos:R:3:cell:I:1";

pub struct XyzReader<R: BufRead> {
    lines: Lines<R>,
    frames_read: usize,
    records: Vec<ParticleRecord>,
}

impl<R: BufRead> XyzReader<R> {
    pub fn new(source: R) -> Self {
        Self {
            lines: Lines::new(source),
            frames_read: 0,
            records: Vec::new(),
        }
    }
}

/// The `key=value` pairs of a comment line, keys in lower case.
fn key_values(comment: &str) -> Result<Vec<(String, String)>, String> {
    let mut pairs = Vec::new();
    let mut rest = comment.trim_start();
    while !rest.is_empty() {
        let end = rest.find(|c: char| c == '=' || c.is_whitespace());
        let Some(end) = end.filter(|&e| rest[e..].starts_with('=')) else {
            // A bare word (a plain XYZ title): skip it.
            let word = rest.find(char::is_whitespace).unwrap_or(rest.len());
            rest = rest[word..].trim_start();
            continue;
        };
        let key = rest[..end].to_ascii_lowercase();
        let after = &rest[end + 1..];
        let (value, next) = if let Some(quoted) = after.strip_prefix('"') {
            let close = quoted
                .find('"')
                .ok_or_else(|| format!("the value of {key} opens a quote it never closes"))?;
            (&quoted[..close], &quoted[close + 1..])
        } else {
            let stop = after.find(char::is_whitespace).unwrap_or(after.len());
            (&after[..stop], &after[stop..])
        };
        pairs.push((key, value.to_string()));
        rest = next.trim_start();
    }
    Ok(pairs)
}

/// The roles of the columns `Properties=` names.
fn columns(properties: &str) -> Result<Vec<Role>, String> {
    let fields: Vec<&str> = properties.split(':').collect();
    if !fields.len().is_multiple_of(3) {
        return Err(format!(
            "Properties={properties} is not a list of name:type:count"
        ));
    }
    let mut roles = Vec::new();
    let (mut has_positions, mut has_cell) = (false, false);
    for property in fields.chunks(3) {
        let (name, kind) = (property[0].to_ascii_lowercase(), property[1]);
        let count: usize = property[2]
            .parse()
            .map_err(|_| format!("property {name} has count {:?}", property[2]))?;
        let integer = |role: Role| {
            if kind == "I" && count == 1 {
                Ok(vec![role])
            } else {
                Err(format!(
                    "property {name} should be an integer column ({name}:I:1)"
                ))
            }
        };
        let these = match name.as_str() {
            "pos" if kind == "R" && count == 3 => {
                has_positions = true;
                vec![Role::Axis(0), Role::Axis(1), Role::Axis(2)]
            }
            "pos" => return Err("property pos should be pos:R:3".into()),
            "cell" | "mol" | "molecule" => {
                has_cell = true;
                integer(Role::Cell)?
            }
            "id" => integer(Role::Id)?,
            "type" | "aggregate" => integer(Role::Type)?,
            _ => vec![Role::Skipped; count],
        };
        roles.extend(these);
    }
    if !has_positions {
        return Err(format!("Properties={properties} has no pos:R:3 column"));
    }
    if !has_cell {
        return Err(format!(
            "Properties={properties} has no cell column (cell:I:1): the cell of each particle"
        ));
    }
    Ok(roles)
}

/// The frame's box from `Lattice=`, `Origin=` and `pbc=`, if it has a lattice.
fn bounds(pairs: &[(String, String)]) -> Result<Option<BoxBounds>, String> {
    let value = |key: &str| {
        pairs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    };
    let Some(lattice) = value("lattice") else {
        return Ok(None);
    };
    let numbers = |text: &str, what: &str, n: usize| -> Result<Vec<f64>, String> {
        let v = text
            .split_ascii_whitespace()
            .map(|t| parse_number(t, what))
            .collect::<Result<Vec<f64>, String>>()?;
        if v.len() == n {
            Ok(v)
        } else {
            Err(format!("{what}=\"{text}\" should hold {n} numbers"))
        }
    };
    let l = numbers(lattice, "Lattice", 9)?;
    if [l[1], l[2], l[3], l[5], l[6], l[7]]
        .iter()
        .any(|&v| v != 0.0)
    {
        return Err(format!(
            "Lattice=\"{lattice}\" is not along x, y and z; only orthorhombic boxes are analysed"
        ));
    }
    let origin = match value("origin") {
        Some(text) => numbers(text, "Origin", 3)?,
        None => vec![0.0; 3],
    };
    let periodic = match value("pbc") {
        Some(text) => {
            let flags: Vec<&str> = text.split_ascii_whitespace().collect();
            let flag = |f: &str| match f.to_ascii_uppercase().as_str() {
                "T" | "TRUE" | "1" => Ok(true),
                "F" | "FALSE" | "0" => Ok(false),
                _ => Err(format!("pbc=\"{text}\" should be three of T and F")),
            };
            match flags.as_slice() {
                [x, y, z] => [flag(x)?, flag(y)?, flag(z)?],
                _ => return Err(format!("pbc=\"{text}\" should be three of T and F")),
            }
        }
        None => [true; 3],
    };
    let diagonal = [l[0], l[4], l[8]];
    Ok(Some(BoxBounds {
        lo: std::array::from_fn(|a| origin[a]),
        hi: std::array::from_fn(|a| origin[a] + diagonal[a]),
        periodic,
    }))
}

/// The particle on one line.
fn record(line: &str, roles: &[Role], index: usize) -> Result<ParticleRecord, String> {
    let mut record = ParticleRecord {
        id: index as u64 + 1,
        cell: 0,
        kind: None,
        position: [0.0; 3],
    };
    let mut values = 0;
    for (k, value) in line.split_ascii_whitespace().enumerate() {
        values += 1;
        match roles.get(k) {
            Some(Role::Id) => record.id = parse_label(value, "id")?,
            Some(Role::Cell) => record.cell = parse_label(value, "cell")?,
            Some(Role::Type) => record.kind = Some(parse_label(value, "type")?),
            Some(&Role::Axis(axis)) => {
                record.position[axis] = parse_number(value, ["x", "y", "z"][axis])?;
            }
            Some(Role::Skipped) | None => {}
        }
    }
    if values != roles.len() {
        return Err(format!(
            "{values} values where the properties name {} columns",
            roles.len()
        ));
    }
    Ok(record)
}

impl<R: BufRead + Send> CellFrameReader for XyzReader<R> {
    fn read_next(&mut self, frame: &mut CellFrame) -> Result<bool, ReadError> {
        let k = self.frames_read;
        let (n, particles) = loop {
            match self.lines.next_line(k)? {
                None => return Ok(false),
                Some((_, line)) if line.trim().is_empty() => continue,
                Some((n, line)) => {
                    let count = line.trim().parse::<usize>().map_err(|_| {
                        line_error(
                            k,
                            n,
                            format!(
                                "expected the particle count, found {:?} (is this an XYZ file?)",
                                line.chars().take(60).collect::<String>()
                            ),
                        )
                    })?;
                    break (n, count);
                }
            }
        };
        let (comment_line, comment) = self.lines.require(k, "the comment line")?;
        let parse = || -> Result<_, String> {
            let pairs = key_values(comment)?;
            let value = |key: &str| pairs.iter().find(|(k, _)| k == key).map(|(_, v)| v.clone());
            let roles = columns(&value("properties").unwrap_or(DEFAULT_PROPERTIES.into()))?;
            let step = match value("step").or_else(|| value("timestep")) {
                Some(text) => Some(
                    text.parse::<i64>()
                        .map_err(|_| format!("step={text} is not an integer"))?,
                ),
                None => None,
            };
            let time = value("time")
                .map(|t| parse_number(&t, "Time"))
                .transpose()?;
            Ok((roles, step, time, bounds(&pairs)?))
        };
        let (roles, step, time, bounds) =
            parse().map_err(|why| line_error(k, comment_line, why))?;
        self.records.clear();
        for i in 0..particles {
            let what = format!("particle {} of {particles} (counted on line {n})", i + 1);
            let (n, line) = self.lines.require(k, &what)?;
            let parsed = record(line, &roles, i);
            let record = parsed.map_err(|why| self.lines.bad_line(k, n, why))?;
            self.records.push(record);
        }
        fill_sorted(k, &mut self.records, frame)?;
        frame.step = step.unwrap_or(k as i64);
        frame.time = time;
        frame.bounds = bounds;
        self.frames_read += 1;
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comments_give_quoted_values_and_skip_bare_words() {
        let pairs =
            key_values(r#"CPD frame Lattice="10 0 0 0 10 0 0 0 8" pbc="F F T" Time=2.5"#).unwrap();
        assert_eq!(
            pairs,
            [
                ("lattice".to_string(), "10 0 0 0 10 0 0 0 8".to_string()),
                ("pbc".into(), "F F T".into()),
                ("time".into(), "2.5".into())
            ]
        );
        assert!(
            key_values(r#"Lattice="1 0 0"#)
                .unwrap_err()
                .contains("quote")
        );
    }

    #[test]
    fn properties_need_positions_and_a_cell_column() {
        let roles = columns("species:S:1:pos:R:3:velo:R:3:mol:I:1:type:I:1").unwrap();
        assert_eq!(roles.len(), 9);
        assert_eq!(roles[6], Role::Skipped);
        assert_eq!((roles[7], roles[8]), (Role::Cell, Role::Type));
        assert!(
            columns("species:S:1:pos:R:3")
                .unwrap_err()
                .contains("no cell")
        );
        assert!(columns("species:S:1:pos:R:2:cell:I:1").is_err());
    }

    #[test]
    fn a_skewed_lattice_is_refused() {
        let pairs = key_values(r#"Lattice="10 1 0 0 10 0 0 0 8""#).unwrap();
        assert!(bounds(&pairs).unwrap_err().contains("orthorhombic"));
    }
}
