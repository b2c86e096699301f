//! Which runs and services are on the bus now (`durian bus ls`, the
//! viewer's search for analyzers).

use super::{BusError, Ipc, ice, quiet_logs, service_name};
use crate::shm::{FrameHeader, ObservablesRecord, Particle};
use iceoryx2::prelude::*;

/// Publishers and subscribers of one of a run's publish-subscribe services
/// (`None` for the event service or one that is gone).
pub fn port_counts(node: &Node<Ipc>, run_id: &str, service: &str) -> Option<(usize, usize)> {
    let name = service_name(run_id, service).ok()?;
    let counts = |c: &iceoryx2::service::dynamic_config::publish_subscribe::DynamicConfig<_>| {
        (c.number_of_publishers(), c.number_of_subscribers())
    };
    match service {
        "frames" | "preview" => node
            .service_builder(&name)
            .publish_subscribe::<[Particle]>()
            .user_header::<FrameHeader>()
            .open()
            .ok()
            .map(|s| counts(s.dynamic_config())),
        "observables" => node
            .service_builder(&name)
            .publish_subscribe::<ObservablesRecord>()
            .open()
            .ok()
            .map(|s| counts(s.dynamic_config())),
        s if s == "run" || s == "end" || s.starts_with("results/") => node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .open()
            .ok()
            .map(|s| counts(s.dynamic_config())),
        _ => None,
    }
}

/// Every durian run on the bus with its services (`frames`, `results/NAME`, ...).
pub fn runs() -> Result<std::collections::BTreeMap<String, Vec<String>>, BusError> {
    quiet_logs();
    let mut runs: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    Ipc::list(iceoryx2::config::Config::global_config(), |service| {
        let name = service.static_details.name().to_string();
        if let Some(rest) = name.strip_prefix("durian/") {
            // Run ids have no '/', service names may (results/NAME).
            if let Some((run, svc)) = rest.split_once('/') {
                runs.entry(run.to_owned()).or_default().push(svc.to_owned());
            }
        }
        CallbackProgression::Continue
    })
    .map_err(ice("list services"))?;
    for services in runs.values_mut() {
        services.sort();
    }
    Ok(runs)
}

/// The analyzers publishing results for run `run_id` now.
pub fn result_services(run_id: &str) -> Result<Vec<String>, BusError> {
    Ok(runs()?
        .remove(run_id)
        .unwrap_or_default()
        .into_iter()
        .filter_map(|s| s.strip_prefix("results/").map(str::to_owned))
        .collect())
}
