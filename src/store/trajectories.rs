//! Uploaded trajectories of other engines: one row each in `trajectories`, the file in
//! `<data>/trajectories/<id>.<format>`. MD trajectories (DCD, XTC, TRR) have an uploaded
//! structure as their topology; CPD particles with cell labels (LAMMPS text dumps, extended
//! XYZ) need none. Job specs name them as `{"trajectory": "<id>"}` (membrane.analyze sources,
//! cpd.analyze).

use std::path::{Path, PathBuf};

use rusqlite::{OptionalExtension, Row, params};
use traj::read::Format;
use traj::read::cells::BoxBounds;

use super::Store;
use super::structures::canonical_structure_id;

/// One row of `trajectories`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryRecord {
    /// A UUID, lower-case and hyphenated.
    pub id: String,
    /// The uploaded structure (PDB, GRO or PSF) whose atoms the frames hold; empty for the
    /// formats of CPD particles with cell labels ([`Format::holds_cells`]), which need none.
    pub structure_id: String,
    pub format: Format,
    pub name: Option<String>,
    pub bytes: u64,
    /// Atoms (CPD: particles) per frame.
    pub atoms: u64,
    pub frames: u64,
    /// What the upload's scan found besides the counts.
    pub span: FrameSpan,
    /// Every frame has its own box.
    pub has_box: bool,
    /// SHA-256 of the file, lower-case hex.
    pub sha256: String,
    /// Unix milliseconds.
    pub created_at: i64,
}

/// What the frames of a trajectory span, by its kind of format.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameSpan {
    /// MD: the time of the first and last frame, ps.
    Times {
        first_time_ps: f64,
        last_time_ps: f64,
    },
    /// CPD particles with cell labels.
    Cells(CellSpan),
}

/// The cells, steps and box of a trajectory of CPD particles.
#[derive(Debug, Clone, PartialEq)]
pub struct CellSpan {
    /// Distinct cells (molecules).
    pub cells: u64,
    pub first_step: i64,
    pub last_step: i64,
    /// The particles carry a type column (LAMMPS `type`, XYZ `type` or `aggregate`).
    pub has_types: bool,
    /// The first frame's box, in the file's length unit.
    pub box_bounds: Option<BoxBounds>,
}

/// `<data>/trajectories`.
pub fn trajectories_dir(data_dir: &Path) -> PathBuf {
    data_dir.join("trajectories")
}

/// Every `{"trajectory": "<id>"}` in a job spec: the JSON path of the field and the id.
pub fn referenced_trajectories(spec: &serde_json::Value) -> Vec<(String, String)> {
    crate::jobs::spec::string_fields(spec, "trajectory")
        .into_iter()
        .map(|(path, id, _)| (path, id.to_string()))
        .collect()
}

/// Why a trajectory could not be deleted.
#[derive(Debug)]
pub enum DeleteTrajectoryError {
    /// Queued or running jobs name it (their ids, at most a few).
    InUse(Vec<String>),
    Io(std::io::Error),
}

impl From<rusqlite::Error> for DeleteTrajectoryError {
    fn from(e: rusqlite::Error) -> Self {
        DeleteTrajectoryError::Io(std::io::Error::other(format!("database: {e}")))
    }
}

const COLUMNS: &str = "id, structure_id, format, name, bytes, atoms, frames, first_time_ps, \
                       last_time_ps, has_box, sha256, created_at, cells, first_step, last_step, \
                       has_types, box_bounds";

fn from_row(row: &Row<'_>) -> rusqlite::Result<TrajectoryRecord> {
    let format: String = row.get(2)?;
    let format = Format::parse(&format).ok_or_else(|| {
        rusqlite::Error::FromSqlConversionFailure(
            2,
            rusqlite::types::Type::Text,
            format!("unknown trajectory format {format:?}").into(),
        )
    })?;
    let span = if format.holds_cells() {
        let box_bounds = row
            .get::<_, Option<String>>(16)?
            .map(|text| serde_json::from_str::<BoxBounds>(&text))
            .transpose()
            .map_err(|e| {
                rusqlite::Error::FromSqlConversionFailure(16, rusqlite::types::Type::Text, e.into())
            })?;
        FrameSpan::Cells(CellSpan {
            cells: row.get::<_, i64>(12)? as u64,
            first_step: row.get(13)?,
            last_step: row.get(14)?,
            has_types: row.get::<_, i64>(15)? != 0,
            box_bounds,
        })
    } else {
        FrameSpan::Times {
            first_time_ps: row.get(7)?,
            last_time_ps: row.get(8)?,
        }
    };
    Ok(TrajectoryRecord {
        id: row.get(0)?,
        structure_id: row.get::<_, Option<String>>(1)?.unwrap_or_default(),
        format,
        name: row.get(3)?,
        bytes: row.get::<_, i64>(4)? as u64,
        atoms: row.get::<_, i64>(5)? as u64,
        frames: row.get::<_, i64>(6)? as u64,
        span,
        has_box: row.get::<_, i64>(9)? != 0,
        sha256: row.get(10)?,
        created_at: row.get(11)?,
    })
}

/// The file name of a trajectory; `id` must be canonical.
pub fn trajectory_file_name(id: &str, format: Format) -> String {
    format!("{id}.{}", format.name())
}

/// Jobs (queued or running) whose spec names `id` in a field `field`, at most five.
pub(super) fn jobs_naming(
    tx: &rusqlite::Transaction<'_>,
    id: &str,
    references: fn(&serde_json::Value) -> Vec<(String, String)>,
) -> rusqlite::Result<Vec<String>> {
    let mut stmt = tx.prepare_cached(
        "SELECT id, spec FROM jobs WHERE status IN ('queued', 'running') \
         AND instr(lower(spec), ?1) > 0 ORDER BY seq",
    )?;
    let rows = stmt
        .query_map([id], |r| {
            Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?))
        })?
        .collect::<rusqlite::Result<Vec<_>>>()?;
    Ok(rows
        .into_iter()
        .filter(|(_, spec)| {
            let spec = serde_json::from_str(spec).unwrap_or(serde_json::Value::Null);
            references(&spec)
                .iter()
                .any(|(_, r)| canonical_structure_id(r).as_deref() == Some(id))
        })
        .map(|(job, _)| job)
        .take(5)
        .collect())
}

impl Store {
    /// The path of a trajectory's file (which may not exist).
    pub fn trajectory_path(&self, record: &TrajectoryRecord) -> PathBuf {
        trajectories_dir(self.data_dir()).join(trajectory_file_name(&record.id, record.format))
    }

    /// A path in the trajectories directory for an upload in progress: it is renamed into
    /// place by [`Store::add_trajectory`] or removed.
    pub fn trajectory_upload_path(&self) -> std::io::Result<PathBuf> {
        let dir = trajectories_dir(self.data_dir());
        std::fs::create_dir_all(&dir)?;
        Ok(dir.join(format!(".upload-{}.part", uuid::Uuid::new_v4())))
    }

    /// Removes the partial files of uploads a killed server left (run at start, before any
    /// upload); returns how many.
    pub fn remove_partial_trajectory_uploads(&self) -> std::io::Result<usize> {
        let dir = trajectories_dir(self.data_dir());
        let entries = match std::fs::read_dir(&dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
            Err(e) => return Err(e),
        };
        let mut removed = 0;
        for entry in entries {
            let path = entry?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if name.starts_with(".upload-") && name.ends_with(".part") {
                std::fs::remove_file(&path)?;
                removed += 1;
            }
        }
        Ok(removed)
    }

    /// Moves the checked file at `upload` into place (it must be in the trajectories
    /// directory, see [`Store::trajectory_upload_path`]), then writes the row.
    pub fn add_trajectory(&self, record: &TrajectoryRecord, upload: &Path) -> std::io::Result<()> {
        let id = canonical_structure_id(&record.id)
            .filter(|c| *c == record.id)
            .ok_or_else(|| {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!("trajectory id {:?} is not a canonical UUID", record.id),
                )
            })?;
        let path = self.trajectory_path(record);
        std::fs::File::open(upload)?.sync_all()?;
        std::fs::rename(upload, &path)?;
        let (times, cells) = match &record.span {
            FrameSpan::Times {
                first_time_ps,
                last_time_ps,
            } => (Some([*first_time_ps, *last_time_ps]), None),
            FrameSpan::Cells(span) => (None, Some(span)),
        };
        let box_bounds = cells
            .and_then(|c| c.box_bounds.as_ref())
            .map(serde_json::to_string)
            .transpose()
            .map_err(std::io::Error::other)?;
        let structure_id = (!record.structure_id.is_empty()).then_some(&record.structure_id);
        let inserted = self.write(|c| {
            c.execute(
                &format!(
                    "INSERT INTO trajectories ({COLUMNS}) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, \
                     ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17)"
                ),
                params![
                    id,
                    structure_id,
                    record.format.name(),
                    record.name,
                    record.bytes as i64,
                    record.atoms as i64,
                    record.frames as i64,
                    times.map(|t| t[0]),
                    times.map(|t| t[1]),
                    record.has_box,
                    record.sha256,
                    record.created_at,
                    cells.map(|c| c.cells as i64),
                    cells.map(|c| c.first_step),
                    cells.map(|c| c.last_step),
                    cells.map(|c| c.has_types),
                    box_bounds,
                ],
            )
        });
        if let Err(e) = inserted {
            let _ = std::fs::remove_file(&path);
            return Err(std::io::Error::other(format!("database: {e}")));
        }
        Ok(())
    }

    /// The trajectory with this id (any spelling of the UUID); `None` for non-UUIDs.
    pub fn get_trajectory(&self, id: &str) -> rusqlite::Result<Option<TrajectoryRecord>> {
        let Some(id) = canonical_structure_id(id) else {
            return Ok(None);
        };
        self.read(|c| {
            c.query_row(
                &format!("SELECT {COLUMNS} FROM trajectories WHERE id = ?1"),
                [id],
                from_row,
            )
            .optional()
        })
    }

    /// A page of trajectories, newest first, and the total number.
    pub fn list_trajectories(
        &self,
        limit: u32,
        offset: u64,
    ) -> rusqlite::Result<(Vec<TrajectoryRecord>, u64)> {
        self.read(|c| {
            let total: i64 = c.query_row("SELECT COUNT(*) FROM trajectories", [], |r| r.get(0))?;
            let mut stmt = c.prepare_cached(&format!(
                "SELECT {COLUMNS} FROM trajectories ORDER BY seq DESC LIMIT ?1 OFFSET ?2"
            ))?;
            let items = stmt
                .query_map(params![limit, offset as i64], from_row)?
                .collect::<rusqlite::Result<Vec<_>>>()?;
            Ok((items, total as u64))
        })
    }

    /// Ids of the trajectories whose topology is structure `structure_id` (canonical), at most
    /// five.
    pub(super) fn trajectories_of_structure(
        tx: &rusqlite::Transaction<'_>,
        structure_id: &str,
    ) -> rusqlite::Result<Vec<String>> {
        let mut stmt = tx.prepare_cached(
            "SELECT id FROM trajectories WHERE structure_id = ?1 ORDER BY seq LIMIT 5",
        )?;
        stmt.query_map([structure_id], |r| r.get(0))?.collect()
    }

    /// Deletes a trajectory's row and then its file; `Ok(false)` when there is none. Refused
    /// while queued or running jobs name it.
    pub fn delete_trajectory(&self, id: &str) -> Result<bool, DeleteTrajectoryError> {
        let Some(id) = canonical_structure_id(id) else {
            return Ok(false);
        };
        let deleted = self.write(|c| {
            let tx = c.transaction()?;
            let users = jobs_naming(&tx, &id, referenced_trajectories)?;
            if !users.is_empty() {
                return Ok(Err(users));
            }
            let row = tx
                .query_row(
                    &format!("DELETE FROM trajectories WHERE id = ?1 RETURNING {COLUMNS}"),
                    [&id],
                    from_row,
                )
                .optional()?;
            tx.commit()?;
            Ok(Ok(row))
        })?;
        let record = match deleted {
            Err(users) => return Err(DeleteTrajectoryError::InUse(users)),
            Ok(None) => return Ok(false),
            Ok(Some(record)) => record,
        };
        match std::fs::remove_file(self.trajectory_path(&record)) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(true),
            Err(e) => Err(DeleteTrajectoryError::Io(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn add_get_list_delete_and_partial_uploads_go_at_start() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let upload = store.trajectory_upload_path().unwrap();
        std::fs::write(&upload, b"frames").unwrap();
        let record = TrajectoryRecord {
            id: uuid::Uuid::new_v4().hyphenated().to_string(),
            structure_id: uuid::Uuid::new_v4().hyphenated().to_string(),
            format: Format::Xtc,
            name: Some("run".into()),
            bytes: 6,
            atoms: 3,
            frames: 2,
            span: FrameSpan::Times {
                first_time_ps: 0.0,
                last_time_ps: 2.0,
            },
            has_box: true,
            sha256: "00".into(),
            created_at: 1,
        };
        store.add_trajectory(&record, &upload).unwrap();
        assert!(!upload.exists());
        assert_eq!(
            store.get_trajectory(&record.id).unwrap().as_ref(),
            Some(&record)
        );
        assert_eq!(store.list_trajectories(10, 0).unwrap().1, 1);
        // A killed upload's partial file goes; the stored trajectory stays.
        let killed = store.trajectory_upload_path().unwrap();
        std::fs::write(&killed, b"half").unwrap();
        assert_eq!(store.remove_partial_trajectory_uploads().unwrap(), 1);
        assert!(!killed.exists() && store.trajectory_path(&record).exists());
        // A queued job naming it keeps it.
        let spec = serde_json::json!({"kind": "k", "sources": [{"trajectory": record.id}]});
        store.insert_job("j1", "k", &spec).unwrap();
        assert!(matches!(
            store.delete_trajectory(&record.id),
            Err(DeleteTrajectoryError::InUse(jobs)) if jobs == ["j1"]
        ));
        assert!(store.cancel_queued("j1").unwrap());
        assert!(store.delete_trajectory(&record.id).unwrap());
        assert!(!store.trajectory_path(&record).exists());
    }

    #[test]
    fn a_cell_trajectory_has_no_topology_and_keeps_its_steps_and_box() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let upload = store.trajectory_upload_path().unwrap();
        std::fs::write(&upload, b"ITEM: TIMESTEP").unwrap();
        let record = TrajectoryRecord {
            id: uuid::Uuid::new_v4().hyphenated().to_string(),
            structure_id: String::new(),
            format: Format::LammpsDump,
            name: None,
            bytes: 14,
            atoms: 220,
            frames: 5,
            span: FrameSpan::Cells(CellSpan {
                cells: 22,
                first_step: 0,
                last_step: 10000,
                has_types: false,
                box_bounds: Some(BoxBounds {
                    lo: [-1.5, 0.0, 0.0],
                    hi: [1.5, 2.0, 8.0],
                    periodic: [false, false, true],
                }),
            }),
            has_box: true,
            sha256: "00".into(),
            created_at: 1,
        };
        store.add_trajectory(&record, &upload).unwrap();
        assert_eq!(
            store.get_trajectory(&record.id).unwrap(),
            Some(record.clone())
        );
        assert!(
            store
                .trajectory_path(&record)
                .ends_with(format!("{}.lammps-dump", record.id))
        );
    }
}
