//! LAMMPS text dumps (`dump ID group custom N file …`, or `atom`-style dumps with `mol`): per
//! frame `ITEM: TIMESTEP`, `ITEM: NUMBER OF ATOMS`, `ITEM: BOX BOUNDS` with the boundary flags
//! of each axis (`pp` periodic; `ff`, `ss`, `mm` or mixed flags not), and `ITEM: ATOMS` naming
//! the columns, in any order: `id`, `mol` (the cell), optionally `type`, and the positions as
//! `xu yu zu` (unwrapped, preferred), `x y z`, `xsu ysu zsu` or `xs ys zs` (scaled by the box);
//! other columns are skipped. `ITEM: TIME` (`dump_modify time yes`) gives the frame's time and
//! `ITEM: UNITS` is skipped. Atoms may come in any order (several MPI ranks without
//! `dump_modify sort id`): the frame is sorted by id.
//!
//! Triclinic boxes (`BOX BOUNDS xy xz yz …`, `abc origin …`) are refused: the analyses use an
//! orthorhombic minimum image. A dump without boundary flags (LAMMPS before 2010) is taken as
//! periodic on every axis, LAMMPS's default boundary.

use std::io::BufRead;

use super::ReadError;
use super::cells::{
    BoxBounds, CellFrame, CellFrameReader, Lines, ParticleRecord, Role, fill_sorted, line_error,
    parse_label, parse_number,
};

pub struct LammpsDumpReader<R: BufRead> {
    lines: Lines<R>,
    frames_read: usize,
    records: Vec<ParticleRecord>,
}

impl<R: BufRead> LammpsDumpReader<R> {
    pub fn new(source: R) -> Self {
        Self {
            lines: Lines::new(source),
            frames_read: 0,
            records: Vec::new(),
        }
    }
}

/// The header items of a frame.
enum Item {
    Timestep,
    Time,
    Units,
    NumberOfAtoms,
    BoxBounds(String),
    Atoms(String),
}

impl Item {
    fn parse(line: &str) -> Result<Item, String> {
        let Some(item) = line.strip_prefix("ITEM:") else {
            return Err(format!(
                "expected an `ITEM:` line, found {:?} (is this a LAMMPS text dump?)",
                line.chars().take(60).collect::<String>()
            ));
        };
        let item = item.trim();
        Ok(match item {
            "TIMESTEP" => Item::Timestep,
            "TIME" => Item::Time,
            "UNITS" => Item::Units,
            "NUMBER OF ATOMS" => Item::NumberOfAtoms,
            _ => {
                if let Some(flags) = item.strip_prefix("BOX BOUNDS") {
                    Item::BoxBounds(flags.to_string())
                } else if let Some(columns) = item.strip_prefix("ATOMS") {
                    Item::Atoms(columns.to_string())
                } else {
                    return Err(format!("unknown item `ITEM: {item}`"));
                }
            }
        })
    }
}

/// Which coordinates a dump gives.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Coordinates {
    Unwrapped,
    Wrapped,
    ScaledUnwrapped,
    Scaled,
}

/// The columns of `ITEM: ATOMS`.
#[derive(Debug)]
struct Columns {
    roles: Vec<Role>,
    coordinates: Coordinates,
}

impl Columns {
    fn parse(names: &str) -> Result<Columns, String> {
        let names: Vec<&str> = names.split_ascii_whitespace().collect();
        let has = |name: &str| names.contains(&name);
        let sets = [
            (Coordinates::Unwrapped, ["xu", "yu", "zu"]),
            (Coordinates::Wrapped, ["x", "y", "z"]),
            (Coordinates::ScaledUnwrapped, ["xsu", "ysu", "zsu"]),
            (Coordinates::Scaled, ["xs", "ys", "zs"]),
        ];
        let (coordinates, axes) = sets
            .into_iter()
            .find(|(_, axes)| axes.iter().all(|a| has(a)))
            .ok_or_else(|| {
                format!(
                    "ITEM: ATOMS {} has no positions: it needs the columns x y z, xu yu zu, xs \
                     ys zs or xsu ysu zsu",
                    names.join(" ")
                )
            })?;
        for (required, why) in [
            ("id", "the particle ids"),
            ("mol", "the cell of each particle (dump … id mol x y z)"),
        ] {
            if !has(required) {
                return Err(format!(
                    "ITEM: ATOMS {} has no {required} column: {why}",
                    names.join(" ")
                ));
            }
        }
        let roles = names
            .iter()
            .map(|&name| match name {
                "id" => Role::Id,
                "mol" => Role::Cell,
                "type" => Role::Type,
                _ => axes
                    .iter()
                    .position(|&a| a == name)
                    .map_or(Role::Skipped, Role::Axis),
            })
            .collect();
        Ok(Columns { roles, coordinates })
    }

    /// The particle on one line of `ITEM: ATOMS`.
    fn record(&self, line: &str, bounds: &BoxBounds) -> Result<ParticleRecord, String> {
        let mut record = ParticleRecord {
            id: 0,
            cell: 0,
            kind: None,
            position: [0.0; 3],
        };
        let mut values = 0;
        for (k, value) in line.split_ascii_whitespace().enumerate() {
            values += 1;
            match self.roles.get(k) {
                Some(Role::Id) => record.id = parse_label(value, "id")?,
                Some(Role::Cell) => record.cell = parse_label(value, "mol")?,
                Some(Role::Type) => record.kind = Some(parse_label(value, "type")?),
                Some(&Role::Axis(axis)) => {
                    record.position[axis] = parse_number(value, ["x", "y", "z"][axis])?;
                }
                Some(Role::Skipped) | None => {}
            }
        }
        if values != self.roles.len() {
            return Err(format!(
                "{values} values where ITEM: ATOMS names {} columns",
                self.roles.len()
            ));
        }
        if matches!(
            self.coordinates,
            Coordinates::Scaled | Coordinates::ScaledUnwrapped
        ) {
            let [s, lo, l] = [record.position, bounds.lo, bounds.lengths()];
            record.position = std::array::from_fn(|axis| lo[axis] + s[axis] * l[axis]);
        }
        Ok(record)
    }
}

/// The periodic axes of the flags after `ITEM: BOX BOUNDS`.
fn periodic_axes(flags: &str) -> Result<[bool; 3], String> {
    let flags: Vec<&str> = flags.split_ascii_whitespace().collect();
    if flags
        .iter()
        .any(|f| matches!(*f, "xy" | "xz" | "yz" | "abc"))
    {
        return Err(format!(
            "the box is triclinic (ITEM: BOX BOUNDS {}); only orthorhombic boxes are analysed",
            flags.join(" ")
        ));
    }
    match flags.as_slice() {
        [] => Ok([true; 3]),
        [x, y, z] => {
            let flag = |f: &str| {
                let valid = f.len() == 2 && f.chars().all(|c| "pfsm".contains(c));
                if valid {
                    Ok(f == "pp")
                } else {
                    Err(format!(
                        "boundary flag {f:?} is not two of p, f, s, m (as `pp`, `ff`, `mm`, `fs`)"
                    ))
                }
            };
            Ok([flag(x)?, flag(y)?, flag(z)?])
        }
        _ => Err(format!(
            "ITEM: BOX BOUNDS {} should give three boundary flags (as `pp pp mm`)",
            flags.join(" ")
        )),
    }
}

impl<R: BufRead + Send> CellFrameReader for LammpsDumpReader<R> {
    fn read_next(&mut self, frame: &mut CellFrame) -> Result<bool, ReadError> {
        let k = self.frames_read;
        let mut started = false;
        let (mut step, mut time, mut atoms, mut bounds) = (None, None, None, None);
        loop {
            let (n, line) = if started {
                self.lines.require(k, "ITEM: ATOMS")?
            } else {
                match self.lines.next_line(k)? {
                    Some(line) => line,
                    None => return Ok(false),
                }
            };
            let line = line.trim();
            if !started && line.is_empty() {
                continue;
            }
            started = true;
            let item = Item::parse(line).map_err(|why| line_error(k, n, why))?;
            match item {
                Item::Timestep => {
                    let (n, value) = self.lines.require(k, "the step")?;
                    step = Some(value.trim().parse::<i64>().map_err(|_| {
                        line_error(k, n, format!("step {:?} is not an integer", value.trim()))
                    })?);
                }
                Item::Time => {
                    let (n, value) = self.lines.require(k, "the time")?;
                    time = Some(
                        parse_number(value.trim(), "time").map_err(|why| line_error(k, n, why))?,
                    );
                }
                Item::Units => {
                    self.lines.require(k, "the units")?;
                }
                Item::NumberOfAtoms => {
                    let (n, value) = self.lines.require(k, "the number of atoms")?;
                    atoms = Some(value.trim().parse::<usize>().map_err(|_| {
                        line_error(
                            k,
                            n,
                            format!("number of atoms {:?} is not a count", value.trim()),
                        )
                    })?);
                }
                Item::BoxBounds(flags) => {
                    let periodic = periodic_axes(&flags).map_err(|why| line_error(k, n, why))?;
                    let mut b = BoxBounds {
                        lo: [0.0; 3],
                        hi: [0.0; 3],
                        periodic,
                    };
                    for axis in 0..3 {
                        let name = ["x", "y", "z"][axis];
                        let (n, value) = self.lines.require(k, &format!("the {name} bounds"))?;
                        let bound = |text: Option<&str>, what: String| {
                            parse_number(text.unwrap_or_default(), &what)
                                .map_err(|why| line_error(k, n, why))
                        };
                        let mut parts = value.split_ascii_whitespace();
                        b.lo[axis] = bound(parts.next(), format!("{name}lo"))?;
                        b.hi[axis] = bound(parts.next(), format!("{name}hi"))?;
                        if parts.next().is_some() || b.hi[axis] < b.lo[axis] {
                            return Err(line_error(
                                k,
                                n,
                                format!("the {name} bounds should be `lo hi` with lo <= hi"),
                            ));
                        }
                    }
                    bounds = Some(b);
                }
                Item::Atoms(names) => {
                    let missing =
                        |what: &str| line_error(k, n, format!("ITEM: ATOMS before ITEM: {what}"));
                    let step = step.ok_or_else(|| missing("TIMESTEP"))?;
                    let atoms = atoms.ok_or_else(|| missing("NUMBER OF ATOMS"))?;
                    let bounds = bounds.ok_or_else(|| missing("BOX BOUNDS"))?;
                    let columns = Columns::parse(&names).map_err(|why| line_error(k, n, why))?;
                    self.records.clear();
                    for i in 0..atoms {
                        let what = format!("atom {} of {atoms}", i + 1);
                        let (n, line) = self.lines.require(k, &what)?;
                        let parsed = columns.record(line, &bounds);
                        let record = parsed.map_err(|why| self.lines.bad_line(k, n, why))?;
                        self.records.push(record);
                    }
                    fill_sorted(k, &mut self.records, frame)?;
                    frame.step = step;
                    frame.time = time;
                    frame.bounds = Some(bounds);
                    self.frames_read += 1;
                    return Ok(true);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_columns_pick_the_unwrapped_positions_and_need_id_and_mol() {
        let c = Columns::parse(" type id x y z mol xu yu zu").unwrap();
        assert_eq!(c.coordinates, Coordinates::Unwrapped);
        assert_eq!(
            c.roles,
            [
                Role::Type,
                Role::Id,
                Role::Skipped,
                Role::Skipped,
                Role::Skipped,
                Role::Cell,
                Role::Axis(0),
                Role::Axis(1),
                Role::Axis(2)
            ]
        );
        assert!(Columns::parse("id x y z").unwrap_err().contains("no mol"));
        assert!(
            Columns::parse("id mol x y")
                .unwrap_err()
                .contains("no positions")
        );
    }

    #[test]
    fn boundary_flags_say_which_axes_are_periodic() {
        assert_eq!(periodic_axes(" mm fs pp").unwrap(), [false, false, true]);
        assert_eq!(periodic_axes("").unwrap(), [true; 3]);
        assert!(
            periodic_axes("xy xz yz pp pp pp")
                .unwrap_err()
                .contains("triclinic")
        );
        assert!(periodic_axes("pp qq pp").unwrap_err().contains("qq"));
    }
}
