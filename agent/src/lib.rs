//! The uplan agent process and its wire protocol (see the distributed-action-selection
//! issue; not built yet).
