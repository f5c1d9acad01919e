//! A reproduction for iceoryx2 (0.10.0), with nothing of mrldm: a
//! subscriber trusts the element count in a received sample's header,
//! which the publishing process can overwrite after loaning the sample.
//! `Sample::payload()` then returns a slice that runs past the publisher's
//! data segment, and reading it faults.
//!
//! ```text
//! cargo run --release -p mrldm-shm --example slice_length_lie [-- CLAIM]
//! ```
//!
//! Expected: the subscriber refuses the sample (or clamps the slice to the
//! chunk). Observed: "payload().len() = CLAIM", then a segmentation fault
//! while summing the slice (CLAIM = 1048576 by default). wire/README.md,
//! "What a host can and cannot do to the service", says how mrldm guards
//! against it.

use iceoryx2::identifiers::{UniqueNodeId, UniquePublisherId};
use iceoryx2::prelude::*;
use iceoryx2::service::header::publish_subscribe::Header;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let claim: u64 = std::env::args().nth(1).map_or(Ok(1 << 20), |a| a.parse())?;
    let node = NodeBuilder::new().create::<ipc::Service>()?;
    let name = format!("slice-length-lie-{}", std::process::id());
    let service = node.service_builder(&name.as_str().try_into()?).publish_subscribe::<[u64]>().open_or_create()?;
    let publisher = service.publisher_builder().initial_max_slice_len(1).create()?;
    let subscriber = service.subscriber_builder().create()?;

    let sample = publisher.loan_slice_uninit(1)?.write_from_fn(|_| 7u64);
    // The header is repr(C): node id, publisher id, number of elements.
    let at = size_of::<UniqueNodeId>() + size_of::<UniquePublisherId>();
    let count = (sample.header() as *const Header as *mut u8).wrapping_add(at).cast::<u64>();
    // SAFETY: the count lies in this process's own loaned sample.
    unsafe {
        assert_eq!(count.read_volatile(), 1, "the header's layout differs from iceoryx2 0.10.0's");
        count.write_volatile(claim);
    }
    sample.send()?;

    let received = subscriber.receive()?.ok_or("no sample")?;
    println!("payload().len() = {} (the publisher allows 1)", received.payload().len());
    let sum: u64 = received.payload().iter().fold(0, |s, &x| s.wrapping_add(x));
    println!("read all of it without a fault (sum {sum}): the claim fit in mapped memory");
    Ok(())
}
