//! Outputs all or nothing: every file of a command is written under a
//! temporary name beside its final one (`.cbdo-PID-NAME`, keeping the
//! extension, which the plot backends read) and renamed into place only
//! when every file is written. On failure (or a panic) the temporary files
//! are removed, the files that were there before are left as they were,
//! and a folder the command created is removed again if it is empty.

use std::path::{Path, PathBuf};

use super::CliError;

/// The files of one command, staged.
pub struct Staging {
    /// `(temporary, final)` per file, in the order staged.
    files: Vec<(PathBuf, PathBuf)>,
    /// The folders this command created, outermost first.
    created: Vec<PathBuf>,
    committed: bool,
}

impl Staging {
    /// Staging for files in `dir`, created (with its missing parents) if it
    /// does not exist. Exit code 2 naming `dir` if it cannot be.
    pub fn in_dir(dir: &Path) -> Result<Self, CliError> {
        let mut created = Vec::new();
        let mut up = Some(dir);
        while let Some(d) = up {
            if d.as_os_str().is_empty() || d.exists() {
                break;
            }
            created.push(d.to_path_buf());
            up = d.parent();
        }
        created.reverse();
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::input(format!("{}: {e}", dir.display())))?;
        if !dir.is_dir() {
            return Err(CliError::input(format!(
                "{}: not a folder (an output folder is needed)",
                dir.display()
            )));
        }
        Ok(Staging {
            files: Vec::new(),
            created,
            committed: false,
        })
    }

    /// Staging for files given by their own paths (their folders must exist).
    pub fn files() -> Self {
        Staging {
            files: Vec::new(),
            created: Vec::new(),
            committed: false,
        }
    }

    /// The temporary path to write `target` at. A target that exists and
    /// is neither a regular file nor a folder (a device such as
    /// `/dev/stdout`, a pipe) is written directly: renaming over it would
    /// replace it.
    pub fn stage(&mut self, target: PathBuf) -> PathBuf {
        let special = std::fs::metadata(&target)
            .map(|m| !m.is_file() && !m.is_dir())
            .unwrap_or(false);
        if special {
            return target;
        }
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "output".to_string());
        let tmp = target.with_file_name(format!(".cbdo-{}-{name}", std::process::id()));
        self.files.push((tmp.clone(), target));
        tmp
    }

    /// Writes `bytes` to `target` (staged). Exit code 2 naming `target`.
    /// The bytes staged for `target` so far (a figure to embed, say).
    pub fn staged_bytes(&self, target: &Path) -> Option<Vec<u8>> {
        let (tmp, _) = self.files.iter().rev().find(|(_, t)| t == target)?;
        std::fs::read(tmp).ok()
    }

    pub fn write(&mut self, target: PathBuf, bytes: impl AsRef<[u8]>) -> Result<(), CliError> {
        let tmp = self.stage(target.clone());
        std::fs::write(&tmp, bytes)
            .map_err(|e| CliError::input(format!("{}: {e}", target.display())))
    }

    /// Maps a writer's error on a staged file to exit code 2 naming the
    /// final path.
    pub fn failed(target: &Path, e: impl std::fmt::Display) -> CliError {
        match target.parent() {
            Some(p) if !p.as_os_str().is_empty() && !p.is_dir() => CliError::input(format!(
                "{}: the folder {} does not exist",
                target.display(),
                p.display()
            )),
            _ => CliError::input(format!("{}: {e}", target.display())),
        }
    }

    /// Renames every staged file into place, after checking that none of
    /// the targets is a folder (the one way a rename within a folder fails
    /// once the files are written), so that a refusal replaces nothing.
    pub fn commit(mut self) -> Result<(), CliError> {
        for (_, target) in &self.files {
            if target.is_dir() {
                return Err(CliError::input(format!(
                    "{}: is a folder, cannot write a file there",
                    target.display()
                )));
            }
        }
        for (tmp, target) in &self.files {
            std::fs::rename(tmp, target)
                .map_err(|e| CliError::input(format!("{}: {e}", target.display())))?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if self.committed {
            return;
        }
        for (tmp, _) in &self.files {
            let _ = std::fs::remove_file(tmp);
        }
        // innermost first; remove_dir refuses a folder that is not empty
        for d in self.created.iter().rev() {
            let _ = std::fs::remove_dir(d);
        }
    }
}
