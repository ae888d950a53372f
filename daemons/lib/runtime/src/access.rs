//! Who may use kestrel's shared memory, and what to tell a user who may not.
//!
//! kestrel builds iceoryx2 with its patched `iceoryx2-cal` (`daemons/vendor/iceoryx2-cal`):
//! every file is group read-write (others nothing) and every directory setgid `2770`, and a
//! shared-memory segment takes the group of the iceoryx2 root directory (`/tmp/iceoryx2`,
//! made `2770 kestrel:kestrel` by `config/systemd/kestrel.tmpfiles.conf`). So the members of
//! that directory's group may subscribe and publish, and nobody else may: iceoryx2 then
//! fails with an error that does not say so (`InternalError`, `InsufficientPermissions`).
//! [`refusal`] looks at the directories themselves for the reason, so that the error says it
//! is a permission problem and which group to join.

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// Why this process may not use the iceoryx2 root directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// The directory this process may not read, write or enter.
    pub dir: PathBuf,
    /// Its mode bits (`0o2770` as kestrel's tmpfiles line makes it).
    pub mode: u32,
    /// The name of its group (the number where it has none).
    pub group: String,
    /// Whether its group may use it: then joining the group is the cure; else the directory
    /// was made by something else (a stock iceoryx2 build, another user's first run).
    pub group_may: bool,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (dir, mode, group) = (self.dir.display(), self.mode & 0o7777, &self.group);
        if self.group_may {
            write!(
                f,
                "permission denied: {dir} (mode {mode:04o}, group {group}) is open to the members of the group \
                 `{group}` only. Join it (`sudo usermod -aG {group} $USER`, then log in again; a systemd unit: \
                 `SupplementaryGroups={group}`) to use kestrel's services"
            )
        } else {
            write!(
                f,
                "permission denied: {dir} (mode {mode:04o}, group {group}) is not open to its group, so it was not \
                 made by kestrel (an iceoryx2 program of another build, or another user's first run made it). \
                 Stop what uses it and remove it, or make it `2770` with kestrel's group \
                 (config/systemd/kestrel.tmpfiles.conf)"
            )
        }
    }
}

/// The directories of `root` (iceoryx2's root path) this process needs and may not use,
/// the first of them; `None` when access is not the problem (or `root` does not exist yet
/// and its parent lets this process make it).
pub fn refusal(root: &Path) -> Option<Refusal> {
    // The root itself, and the subdirectories every node writes into.
    let dirs = [root.to_path_buf(), root.join("nodes"), root.join("services")];
    let mut first = true;
    for dir in dirs {
        let Ok(meta) = std::fs::metadata(&dir) else {
            if first {
                // No root yet: iceoryx2 makes it, if the nearest existing ancestor lets us.
                let parent = dir.ancestors().skip(1).find(|p| p.is_dir())?;
                return refused(parent);
            }
            continue;
        };
        first = false;
        if !meta.is_dir() {
            continue;
        }
        if let Some(r) = refused(&dir) {
            return Some(r);
        }
    }
    None
}

/// `dir` if this process's effective ids may not read, write and enter it.
fn refused(dir: &Path) -> Option<Refusal> {
    let c = CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: a NUL-terminated path; faccessat only reads it.
    let ok =
        unsafe { libc::faccessat(libc::AT_FDCWD, c.as_ptr(), libc::R_OK | libc::W_OK | libc::X_OK, libc::AT_EACCESS) };
    if ok == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::EACCES) {
        return None;
    }
    let meta = std::fs::metadata(dir).ok()?;
    Some(Refusal {
        dir: dir.to_path_buf(),
        mode: meta.mode(),
        group: group_name(meta.gid()),
        group_may: meta.mode() & 0o070 == 0o070,
    })
}

/// The name of group `gid` (through NSS, as `ls -l` shows it), or its number.
pub fn group_name(gid: u32) -> String {
    let mut group = std::mem::MaybeUninit::<libc::group>::uninit();
    let mut buf = vec![0 as libc::c_char; 4096];
    let mut found: *mut libc::group = std::ptr::null_mut();
    // SAFETY: getgrgid_r writes into `group` and `buf` (of the length given) and points
    // `found` at `group` on success; the name is read before `buf` goes away.
    unsafe {
        let rc = libc::getgrgid_r(gid, group.as_mut_ptr(), buf.as_mut_ptr(), buf.len(), &mut found);
        if rc == 0 && !found.is_null() && !(*found).gr_name.is_null() {
            return std::ffi::CStr::from_ptr((*found).gr_name).to_string_lossy().into_owned();
        }
    }
    gid.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_accessible_root_or_one_yet_to_be_made_is_no_refusal() {
        let dir = tempfile::tempdir().expect("dir");
        assert_eq!(refusal(dir.path()), None);
        assert_eq!(refusal(&dir.path().join("iceoryx2/")), None);
    }

    #[test]
    fn the_message_says_permission_and_names_the_group_to_join() {
        let r = Refusal { dir: "/tmp/iceoryx2".into(), mode: 0o42770, group: "kestrel".into(), group_may: true };
        let text = r.to_string();
        assert!(text.starts_with("permission denied: /tmp/iceoryx2 (mode 2770, group kestrel)"), "{text}");
        assert!(text.contains("usermod -aG kestrel"), "{text}");
        let r = Refusal { group_may: false, mode: 0o40700, group: "root".into(), ..r };
        assert!(r.to_string().contains("not made by kestrel"), "{r}");
    }

    #[test]
    fn group_zero_is_named() {
        assert_eq!(group_name(0), "root");
    }
}
