//! iceoryx2's file-backed dynamic storage, except that once the file is made only its creator may
//! write it (mode 0640): what [`crate::access::Service`] uses for data segments — the payload a
//! publisher, client or server writes and everyone else maps read-only. A member of the group can
//! read them but not scribble into another process's samples.
//!
//! iceoryx2 0.10 has no per-storage mode: with its `dev_permissions` feature every file ends at
//! 0666, so this narrows it right after iceoryx2's own `create` returns. For those microseconds
//! the file is open to the group (see the README's access-control section).

use core::fmt::Debug;
use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::time::Duration;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::PermissionsExt;

use iceoryx2::prelude::ZeroCopySend;
use iceoryx2_bb_container::semantic_string::SemanticString;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_memory::bump_allocator::BumpAllocator;
use iceoryx2_bb_posix::file::AccessMode;
use iceoryx2_bb_system_types::file_name::FileName;
use iceoryx2_bb_system_types::path::Path;
use iceoryx2_cal::dynamic_storage::file::{Builder as FileBuilder, Storage as FileStorage};
use iceoryx2_cal::dynamic_storage::*;
use iceoryx2_cal::named_concept::*;

/// The mode of a data segment: its creator reads and writes, the group reads.
pub const SEGMENT_MODE: u32 = 0o640;

/// See the module docs.
#[derive(Debug)]
pub struct OwnerWritable<T: Send + Sync + Debug + ZeroCopySend>(FileStorage<T>);

/// Its builder: iceoryx2's, plus the name and configuration, to find the file afterwards.
#[derive(Debug)]
pub struct Builder<'b, T: Send + Sync + Debug + ZeroCopySend> {
    inner: FileBuilder<'b, T>,
    name: FileName,
    config: <FileStorage<T> as NamedConceptMgmt>::Configuration,
}

impl<T: Send + Sync + Debug + ZeroCopySend> NamedConceptBuilder<OwnerWritable<T>>
    for Builder<'_, T>
{
    fn new(name: &FileName) -> Self {
        Self {
            inner: FileBuilder::new(name),
            name: *name,
            config: Default::default(),
        }
    }

    fn config(mut self, config: &<OwnerWritable<T> as NamedConceptMgmt>::Configuration) -> Self {
        self.config = config.clone();
        self.inner = self.inner.config(config);
        self
    }
}

impl<'b, T: Send + Sync + Debug + ZeroCopySend> DynamicStorageBuilder<'b, T, OwnerWritable<T>>
    for Builder<'b, T>
{
    fn has_ownership(mut self, value: bool) -> Self {
        self.inner = self.inner.has_ownership(value);
        self
    }

    fn enable_global_access(mut self, value: bool) -> Self {
        self.inner = self.inner.enable_global_access(value);
        self
    }

    fn supplementary_size(mut self, value: usize) -> Self {
        self.inner = self.inner.supplementary_size(value);
        self
    }

    fn timeout(mut self, value: Duration) -> Self {
        self.inner = self.inner.timeout(value);
        self
    }

    fn initializer<F: FnMut(&mut MaybeUninit<T>, &mut BumpAllocator) -> bool + 'b>(
        mut self,
        value: F,
    ) -> Self {
        self.inner = self.inner.initializer(value);
        self
    }

    fn create(self) -> Result<OwnerWritable<T>, DynamicStorageCreateError> {
        let (inner, probe) = self.split();
        let s = inner.create()?;
        probe.narrow();
        Ok(OwnerWritable(s))
    }

    fn open(self, access_mode: AccessMode) -> Result<OwnerWritable<T>, DynamicStorageOpenError> {
        self.inner.open(access_mode).map(OwnerWritable)
    }

    fn open_or_create(self) -> Result<OwnerWritable<T>, DynamicStorageOpenOrCreateError> {
        let (inner, probe) = self.split();
        let s = inner.open_or_create()?;
        if s.has_ownership() {
            probe.narrow(); // made here, not opened
        }
        Ok(OwnerWritable(s))
    }
}

/// Where the file is, apart from the builder that `create` consumes.
struct Probe<T: Send + Sync + Debug + ZeroCopySend> {
    name: FileName,
    config: <FileStorage<T> as NamedConceptMgmt>::Configuration,
}

impl<T: Send + Sync + Debug + ZeroCopySend> Probe<T> {
    fn narrow(&self) {
        let path = self.config.path_for(&self.name);
        let path = std::path::Path::new(std::ffi::OsStr::from_bytes(path.as_bytes()));
        // If it fails the file stays as iceoryx2 made it (in the group-only directory).
        let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(SEGMENT_MODE));
    }
}

impl<'b, T: Send + Sync + Debug + ZeroCopySend> Builder<'b, T> {
    fn split(self) -> (FileBuilder<'b, T>, Probe<T>) {
        (
            self.inner,
            Probe {
                name: self.name,
                config: self.config,
            },
        )
    }
}

impl<T: Send + Sync + Debug + ZeroCopySend> Abandonable for OwnerWritable<T> {
    unsafe fn abandon_in_place(this: NonNull<Self>) {
        // SAFETY: `this` points to a valid OwnerWritable (the caller's contract), whose only
        // field is the inner storage.
        unsafe { FileStorage::abandon_in_place(NonNull::from_mut(&mut (*this.as_ptr()).0)) }
    }
}

impl<T: Send + Sync + Debug + ZeroCopySend> NamedConcept for OwnerWritable<T> {
    fn name(&self) -> &FileName {
        self.0.name()
    }
}

impl<T: Send + Sync + Debug + ZeroCopySend> NamedConceptMgmt for OwnerWritable<T> {
    type Configuration = <FileStorage<T> as NamedConceptMgmt>::Configuration;

    unsafe fn remove_cfg(
        name: &FileName,
        cfg: &Self::Configuration,
    ) -> Result<bool, NamedConceptRemoveError> {
        // SAFETY: the caller's contract, passed on.
        unsafe { FileStorage::<T>::remove_cfg(name, cfg) }
    }

    fn does_exist_cfg(
        name: &FileName,
        cfg: &Self::Configuration,
    ) -> Result<bool, NamedConceptDoesExistError> {
        FileStorage::<T>::does_exist_cfg(name, cfg)
    }

    fn list_cfg(cfg: &Self::Configuration) -> Result<Vec<FileName>, NamedConceptListError> {
        FileStorage::<T>::list_cfg(cfg)
    }

    fn default_prefix() -> FileName {
        FileStorage::<T>::default_prefix()
    }

    fn default_path_hint() -> Path {
        FileStorage::<T>::default_path_hint()
    }

    fn remove_path_hint(value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        FileStorage::<T>::remove_path_hint(value)
    }
}

impl<T: Send + Sync + Debug + ZeroCopySend> DynamicStorage<T> for OwnerWritable<T> {
    type Builder<'b> = Builder<'b, T>;

    fn does_support_persistency() -> bool {
        FileStorage::<T>::does_support_persistency()
    }

    fn has_ownership(&self) -> bool {
        self.0.has_ownership()
    }

    fn release_ownership(&self) {
        self.0.release_ownership()
    }

    fn acquire_ownership(&self) {
        self.0.acquire_ownership()
    }

    fn get(&self) -> &T {
        self.0.get()
    }

    fn default_suffix() -> FileName {
        <FileStorage<T> as DynamicStorage<T>>::default_suffix()
    }

    unsafe fn __internal_set_type_name_in_config(
        config: &mut Self::Configuration,
        type_name: &str,
    ) {
        // SAFETY: the caller's contract, passed on.
        unsafe { FileStorage::<T>::__internal_set_type_name_in_config(config, type_name) }
    }
}
