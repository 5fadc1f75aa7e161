//! A parameter request that reaches a node before the node has matched the client's response
//! reader is answered once that reader matches. The response writer is volatile, so a reply
//! written before the match went to nobody and the client waited for good (`ros2 param get` right
//! after `wait_for_service`, rarely). ros2-client now holds the reply until the match, as
//! rmw_fastrtps does.
//!
//! Raw RustDDS clients, so that the request can name a response reader that does not exist yet:
//! participant A sends request 1 naming participant B (any reader of B counts), then request 2
//! naming itself, and waits for reply 2; the node answers in order, so request 1 has been handled
//! by then. Only then does B create its response reader: it must still get reply 1.

use coverage_nodes::ros::context;
use futures::{Stream, StreamExt};
use ros2_client::dds::rustdds::{
    self, no_key, policy, CDRDeserializerAdapter, CDRSerializerAdapter, DomainParticipant, QosPolicies,
    QosPolicyBuilder, RTPSEntity, SampleIdentity, SequenceNumber, StatusEvented, TopicKind, WriteOptionsBuilder, GUID,
};
use ros2_client::rcl_interfaces::{GetParametersRequest, GetParametersResponse};
use ros2_client::{NodeName, NodeOptions, ParameterValue};
use std::time::Duration;

const REQUEST: (&str, &str) =
    ("rq/param_reply_node/get_parametersRequest", "rcl_interfaces::srv::dds_::GetParameters_Request_");
const REPLY: (&str, &str) =
    ("rr/param_reply_node/get_parametersReply", "rcl_interfaces::srv::dds_::GetParameters_Response_");

fn qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(policy::Reliability::Reliable { max_blocking_time: rustdds::Duration::from_millis(100) })
        .durability(policy::Durability::Volatile)
        .history(policy::History::KeepLast { depth: 10 })
        .build()
}

fn reply_reader(
    dp: &DomainParticipant,
) -> no_key::DataReader<GetParametersResponse, CDRDeserializerAdapter<GetParametersResponse>> {
    let topic = dp.create_topic(REPLY.0.into(), REPLY.1.into(), &qos(), TopicKind::NoKey).unwrap();
    dp.create_subscriber(&qos()).unwrap().create_datareader_no_key(&topic, Some(qos())).unwrap()
}

/// A GUID of `dp`'s participant with a writer's entity kind: a request naming it is answered to
/// any reader of that participant (what ros2-client's own clients send).
fn writer_of(dp: &DomainParticipant, key: u8) -> GUID {
    let mut b = dp.guid().to_bytes();
    b[12..].copy_from_slice(&[0, 0x7e, key, 0x03]);
    GUID::from_bytes(b)
}

async fn next_reply<E>(
    st: &mut (impl Stream<Item = Result<no_key::DataSample<GetParametersResponse>, E>> + Unpin),
    within: Duration,
) -> Option<(GetParametersResponse, SampleIdentity)> {
    let s = tokio::time::timeout(within, st.next()).await.ok()??.ok()?;
    let id = s.sample_info().related_sample_identity()?;
    Some((s.into_value(), id))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_answered_before_its_reader_matched_reaches_the_reader_once_it_does() {
    let domain = 172;
    let ctx = context(domain).unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/", "param_reply_node").unwrap(),
            NodeOptions::new().start_parameter_services(true).declare_parameter("answer", ParameterValue::Integer(42)),
        )
        .unwrap();
    let spin = tokio::spawn(node.spinner().unwrap().spin());

    let a = DomainParticipant::new(domain).unwrap();
    let b = DomainParticipant::new(domain).unwrap();
    let rq = a.create_topic(REQUEST.0.into(), REQUEST.1.into(), &qos(), TopicKind::NoKey).unwrap();
    let w = a
        .create_publisher(&qos())
        .unwrap()
        .create_datawriter_no_key::<GetParametersRequest, CDRSerializerAdapter<GetParametersRequest>>(&rq, Some(qos()))
        .unwrap();
    let a_reader = reply_reader(&a);
    // Both of A's endpoints matched with the node's: their first status events.
    {
        let mut ws = w.as_async_status_stream();
        tokio::time::timeout(Duration::from_secs(30), ws.next()).await.expect("A's request writer matched the node");
        let mut rs = a_reader.as_async_status_stream();
        tokio::time::timeout(Duration::from_secs(30), rs.next()).await.expect("A's reply reader matched the node");
    }
    let mut a_replies = a_reader.async_sample_stream();

    let ask = |names: &[&str], client: GUID, sn: i64| {
        let id = SampleIdentity { writer_guid: client, sequence_number: SequenceNumber::new(sn) };
        let req = GetParametersRequest { names: names.iter().map(|s| s.to_string()).collect() };
        w.write_with_options(req, WriteOptionsBuilder::new().related_sample_identity(id).build()).unwrap();
    };
    ask(&["answer"], writer_of(&b, 1), 1);
    ask(&["answer"], writer_of(&a, 2), 2);
    // A's reader gets every reply the node sends while it is matched (clients filter them by
    // identity): read up to its own.
    loop {
        let (_, id) = next_reply(&mut a_replies, Duration::from_secs(20)).await.expect("reply 2 reaches A");
        if id.writer_guid == writer_of(&a, 2) {
            break;
        }
    }

    // Request 1 has been handled: B's reader appears only now.
    let mut b_replies = reply_reader(&b).async_sample_stream();
    let (reply, id) = next_reply(&mut b_replies, Duration::from_secs(20))
        .await
        .expect("reply 1 reaches B's reader, which matched after the request was answered");
    assert_eq!(id.writer_guid, writer_of(&b, 1));
    assert_eq!(reply.values.len(), 1);
    assert_eq!(reply.values[0].int_value, 42);
    spin.abort();
    drop(node);
}
