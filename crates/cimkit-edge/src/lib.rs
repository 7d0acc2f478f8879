//! cimkit-edge: what travels between a cimkit edge service, the site's perception and its CAVs.
//! The message module (`asn1/cimkit-edge-v1.asn`, UPER) in Rust (`messages`), its checked codec
//! (`codec`), and the mapping between messages and the core's environment model and maneuvers
//! (`convert`); the standard's CAM, CPM and MAPEM and the site's frame on WGS84 (`etsi`). The
//! planners themselves are cimkit-core's; this crate speaks for them.

pub mod association;
pub mod client;
pub mod codec;
pub mod convert;
pub mod etsi;
pub mod messages;
pub mod resolution;
pub mod site;

pub use codec::{decode, encode, MessageError, MAX_MESSAGE_BYTES};
pub use messages::{EdgeMessage, PROTOCOL_VERSION};
pub use site::{Site, SitePlanner, Stats};
