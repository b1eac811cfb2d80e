//! Who may reach hubod: everything iceoryx2 creates for hubo-rs — shared memory, sockets, locks —
//! lives in one directory, `/dev/shm/hubo` (or `$HUBO_IPC_DIR`), of mode 0770. Its owner and
//! its group (`hubo` on the robot) get in; nobody else can even look inside.
//!
//! iceoryx2 0.10 knows two permission schemes: owner-only, which shuts out the group, and
//! `dev_permissions`, which opens every file to everyone. hubo-rs takes the second for the files
//! and closes them with the directory (each instance has its own directory inside it,
//! [`instance_dir`]): [`Service`] is iceoryx2's inter-process service with every
//! shared-memory segment file-backed inside that directory (on tmpfs, as `/dev/shm` itself is)
//! instead of in the flat, world-writable `/dev/shm`.

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::event::trigger::State;
use iceoryx2_cal::event::trigger::unix_datagram_socket::GenericUnixDatagramSocketTrigger;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::*;

use crate::channels::IpcError;

/// Environment variable naming the directory; unset: [`DEFAULT_IPC_DIR`].
pub const IPC_DIR_ENV: &str = "HUBO_IPC_DIR";
/// Where hubo-rs's shared memory lives by default (tmpfs on every Linux).
pub const DEFAULT_IPC_DIR: &str = "/dev/shm/hubo";
/// The directory's mode: owner and group read, write and enter; nobody else. (What iceoryx2
/// makes inside is open to all, so the files' own group does not matter.)
pub const IPC_DIR_MODE: u32 = 0o770;

/// iceoryx2's inter-process service with every segment in the hubo-rs directory (see the module
/// docs); otherwise the same parts as `iceoryx2::service::ipc::Service`.
#[derive(Debug, Clone)]
pub struct Service {}

type FileStorage<T> = dynamic_storage::file::Storage<T>;
/// A data segment: iceoryx2's file-backed shared memory, writable by its creator only.
type Segment = shared_memory::common::details::Memory<
    PoolAllocator,
    crate::owner_writable::OwnerWritable<
        shared_memory::common::details::AllocatorDetails<PoolAllocator>,
    >,
>;

impl iceoryx2::service::Service for Service {
    type StaticStorage = static_storage::file::Storage;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<
        T: core::fmt::Debug + Send + Sync + iceoryx2::prelude::ZeroCopySend + 'static,
    > = FileStorage<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<
        T: core::fmt::Debug + Send + Sync + iceoryx2::prelude::ZeroCopySend + 'static,
    > = FileStorage<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = Segment;
    type ResizableSharedMemory =
        resizable_shared_memory::dynamic::DynamicMemory<PoolAllocator, Segment>;
    type Connection = zero_copy_connection::file::Connection;
    type Event = GenericUnixDatagramSocketTrigger<
        RelocatableCountingBitSet,
        FileStorage<State<RelocatableCountingBitSet, ()>>,
    >;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<
        T: Send + core::fmt::Debug + iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable,
    > = arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<
        K: Send + Sync + core::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static,
    > = FileStorage<K>;
    type BlackboardPayload = shared_memory::file::Memory<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<Service> for Service {}

/// The directory in use: `$HUBO_IPC_DIR`, else [`DEFAULT_IPC_DIR`].
pub fn ipc_dir() -> PathBuf {
    match std::env::var_os(IPC_DIR_ENV) {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(DEFAULT_IPC_DIR),
    }
}

/// The directory of `instance`'s iceoryx2 files, inside [`ipc_dir`]: one per instance, so that
/// hubod can remove what dead processes left of its own instance and touch no other.
pub fn instance_dir(instance: &crate::channels::Instance) -> PathBuf {
    ipc_dir().join(instance.name())
}

/// The mode of an instance's directory and of iceoryx2's `nodes` and `services` inside it:
/// the group may enter and make files; setgid, so every file belongs to the group. (Not sticky:
/// hubod must remove what a dead client of another user left.)
pub const INSTANCE_DIR_MODE: u32 = 0o2770;

/// For hubod, after [`prepare_dir`]: makes `instance`'s directory inside it, and iceoryx2's
/// `nodes` and `services` in it ([`INSTANCE_DIR_MODE`], the group of the directory around it).
pub fn prepare_instance_dir(instance: &crate::channels::Instance) -> Result<PathBuf, IpcError> {
    let dir = instance_dir(instance);
    let parent_gid = std::fs::metadata(ipc_dir())
        .map_err(|e| IpcError::IpcDir {
            dir: ipc_dir().display().to_string(),
            reason: e.to_string(),
        })?
        .gid();
    for d in [dir.clone(), dir.join("nodes"), dir.join("services")] {
        let io = |e: std::io::Error| IpcError::IpcDir {
            dir: d.display().to_string(),
            reason: e.to_string(),
        };
        match std::fs::create_dir(&d) {
            Ok(()) => {
                // Fails only if this process is not in that group: then its own group stays.
                let _ = std::os::unix::fs::chown(&d, None, Some(parent_gid));
                std::fs::set_permissions(&d, std::fs::Permissions::from_mode(INSTANCE_DIR_MODE))
                    .map_err(io)?;
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(io(e)),
        }
    }
    Ok(dir)
}

fn group_name(gid: u32) -> String {
    // SAFETY: getgrgid returns a pointer into static storage or null; read at once.
    unsafe {
        let g = libc::getgrgid(gid);
        if g.is_null() || (*g).gr_name.is_null() {
            return gid.to_string();
        }
        std::ffi::CStr::from_ptr((*g).gr_name)
            .to_string_lossy()
            .into_owned()
    }
}

/// Whether this process (effective ids) may read, write and enter `dir`.
fn may_enter(dir: &Path) -> bool {
    let Ok(c) = CString::new(dir.as_os_str().as_bytes()) else {
        return false;
    };
    // SAFETY: a valid C string; AT_EACCESS checks the effective ids, as open() would.
    unsafe {
        libc::faccessat(
            libc::AT_FDCWD,
            c.as_ptr(),
            libc::R_OK | libc::W_OK | libc::X_OK,
            libc::AT_EACCESS,
        ) == 0
    }
}

/// For hubod: creates the directory (mode 0770, this process's group) or checks that the one
/// there is a directory closed to others. Refuses one that anyone could enter.
pub fn prepare_dir(dir: &Path) -> Result<(), IpcError> {
    let shown = dir.display().to_string();
    let io = |e: std::io::Error| IpcError::IpcDir {
        dir: shown.clone(),
        reason: e.to_string(),
    };
    match std::fs::symlink_metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if let Some(parent) = dir.parent() {
                std::fs::create_dir_all(parent).map_err(io)?;
            }
            match std::fs::create_dir(dir) {
                Ok(()) => {
                    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(IPC_DIR_MODE))
                        .map_err(io)?
                }
                // Another hubod (other instance) made it meanwhile: check it like any other.
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(io(e)),
            }
        }
        Err(e) => return Err(io(e)),
        Ok(_) => {}
    }
    let meta = std::fs::symlink_metadata(dir).map_err(io)?;
    if !meta.file_type().is_dir() {
        return Err(IpcError::IpcDir {
            dir: shown,
            reason: "not a directory (a symlink or file is not accepted)".into(),
        });
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o007 != 0 {
        return Err(IpcError::IpcDir {
            dir: shown.clone(),
            reason: format!(
                "its mode is {mode:04o}: anyone on this machine could reach the robot's shared memory; `chmod 770 {shown}`"
            ),
        });
    }
    check_dir(dir).map(|_| ())
}

/// For clients: whether this process may use the directory. `Ok(false)`: it does not exist (no
/// hubod has run since boot).
pub fn check_dir(dir: &Path) -> Result<bool, IpcError> {
    match std::fs::symlink_metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => Err(IpcError::NotInGroup {
            dir: dir.display().to_string(),
            group: "hubo".into(),
        }),
        Err(e) => Err(IpcError::IpcDir {
            dir: dir.display().to_string(),
            reason: e.to_string(),
        }),
        Ok(_) if may_enter(dir) => Ok(true),
        Ok(meta) => Err(IpcError::NotInGroup {
            dir: dir.display().to_string(),
            group: group_name(meta.gid()),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(tag: &str) -> PathBuf {
        std::env::temp_dir().join(format!("hubo-ipc-dir-{tag}-{}", std::process::id()))
    }

    #[test]
    fn a_new_directory_is_made_0770_and_an_open_one_is_refused() {
        let d = temp("new");
        let _ = std::fs::remove_dir_all(&d);
        prepare_dir(&d).unwrap();
        assert_eq!(std::fs::metadata(&d).unwrap().mode() & 0o7777, IPC_DIR_MODE);
        assert!(check_dir(&d).unwrap());
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = prepare_dir(&d).unwrap_err().to_string();
        assert!(e.contains("mode is 0777") && e.contains("chmod 770"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
        assert!(!check_dir(&d).unwrap(), "a missing directory: no hubod ran");
    }

    #[test]
    fn a_file_in_its_place_is_refused() {
        let d = temp("file");
        std::fs::write(&d, "x").unwrap();
        let e = prepare_dir(&d).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        std::fs::remove_file(&d).unwrap();
    }
}
