//! Reading the MAVLink 2 signing key file: present, private to its owner, and a key.

use crate::mav::signing::{KeyError, SigningKey};
use std::path::{Path, PathBuf};

/// Why the signing key file cannot be used (each names the file).
#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    /// It cannot be read.
    #[error("[mavlink] signing_key_file {}: cannot read it", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Group or others may read or write it.
    #[error(
        "[mavlink] signing_key_file {}: mode {mode:o} lets group or others use the key; \
         `chmod 600` it (owned by the service user)",
        path.display()
    )]
    Permissions {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// Its text is not a key.
    #[error("[mavlink] signing_key_file {}: {source}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        #[source]
        source: KeyError,
    },
}

/// The key in `path`: refused when group or others have any access to the file.
pub fn load_signing_key(path: &Path) -> Result<SigningKey, KeyFileError> {
    use std::os::unix::fs::PermissionsExt;
    let read = |source| KeyFileError::Read {
        path: path.to_path_buf(),
        source,
    };
    let mode = std::fs::metadata(path).map_err(read)?.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(KeyFileError::Permissions {
            path: path.to_path_buf(),
            mode,
        });
    }
    let text = std::fs::read_to_string(path).map_err(read)?;
    SigningKey::parse(&text).map_err(|source| KeyFileError::Format {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn a_private_key_file_loads_and_a_shared_or_empty_one_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("key");
        std::fs::write(&p, "correct horse\n").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(
            load_signing_key(&p).unwrap(),
            SigningKey::from_passphrase("correct horse")
        );
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = load_signing_key(&p).unwrap_err().to_string();
        assert!(
            e.contains("mode 644") && e.contains(&p.display().to_string()),
            "{e}"
        );
        std::fs::write(&p, "\n").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o400)).unwrap();
        let e = load_signing_key(&p).unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
        let e = load_signing_key(&dir.path().join("nope"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope") && e.contains("cannot read"), "{e}");
    }
}
