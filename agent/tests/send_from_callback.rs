//! An agent sends from the Zenoh callback that received the message it answers, on the one
//! Zenoh thread it runs ([`uplan_agent::run::ZENOH_RUNTIME`]). That thread also drains
//! Zenoh's transmission queue, two batches of 64 KiB per priority. A message of more
//! batches than are free must therefore not be put from there with blocking congestion
//! control: the put would wait for the very thread it holds. This test answers pings
//! from the callback, through the agent's [`Outbox`]: with one message of 1 KiB, with
//! six small ones at once (a parent's choices and decision on one link, the case that
//! express messages of a batch each got stuck on), with 300 KiB (five fragments), and
//! with a small one right behind a large one; every answer must arrive.
//!
//! Its own test binary, so its own process: Zenoh reads `ZENOH_RUNTIME` once, when it
//! first starts a runtime, and every session of a process shares those threads.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use uplan_agent::outbox::Outbox;
use uplan_agent::wire::{Counters, Sent};

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

fn peer(listen: Option<u16>, connect: Option<u16>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    let eps = |p: Option<u16>| match p {
        Some(p) => format!("[\"tcp/127.0.0.1:{p}\"]"),
        None => "[]".to_string(),
    };
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
        ("listen/endpoints", eps(listen)),
        ("connect/endpoints", eps(connect)),
    ] {
        c.insert_json5(k, &v).unwrap();
    }
    c
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn large_answers_from_a_callback_arrive() {
    // Before any Zenoh runtime exists in this process (see the module doc).
    uplan_agent::run::default_zenoh_runtime();
    let port = free_port();
    let asker = zenoh::open(peer(Some(port), None)).await.unwrap();
    let answerer = zenoh::open(peer(None, Some(port))).await.unwrap();

    let outbox = Outbox::declare(&answerer, "answerer", vec!["t/answer".into()], None)
        .await
        .unwrap();
    let outbox = Arc::new(Mutex::new(outbox));
    let _ask = {
        let outbox = outbox.clone();
        answerer
            .declare_subscriber("t/ask")
            .callback(move |s| {
                let ask = s.payload().to_bytes();
                let mut outbox = outbox.lock().unwrap();
                let mut c = Counters::default();
                for pair in ask.chunks(8) {
                    let count = u32::from_le_bytes(pair[..4].try_into().unwrap());
                    let size = u32::from_le_bytes(pair[4..].try_into().unwrap());
                    for _ in 0..count {
                        let answer = vec![7u8; size as usize];
                        outbox.send("t/answer", None, 0, answer, Sent::Other, &mut c);
                    }
                }
            })
            .await
            .unwrap()
    };
    let got = Arc::new(AtomicUsize::new(0));
    let _answers = {
        let got = got.clone();
        asker
            .declare_subscriber("t/answer")
            .callback(move |s| {
                got.fetch_add(s.payload().len(), Ordering::SeqCst);
            })
            .await
            .unwrap()
    };
    let ask = asker.declare_publisher("t/ask").await.unwrap();
    // Until the two peers see each other's subscriptions.
    for _ in 0..300 {
        if ask.matching_status().await.unwrap().matching() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }

    let mut want = 0;
    // Each ask: (how many answers, of what size), in order.
    let asks: [&[(u32, u32)]; 4] = [
        &[(1, 1024)],
        &[(6, 100)],
        &[(1, 300 * 1024)],
        &[(1, 300 * 1024), (3, 100)],
    ];
    for pairs in asks {
        let mut bytes = Vec::new();
        for &(count, size) in pairs {
            want += (count * size) as usize;
            bytes.extend(count.to_le_bytes());
            bytes.extend(size.to_le_bytes());
        }
        ask.put(bytes).await.unwrap();
        // Zenoh closes a transport whose blocked put waited 5 s; 3 s is plenty here.
        for _ in 0..300 {
            if got.load(Ordering::SeqCst) >= want {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        assert_eq!(
            got.load(Ordering::SeqCst),
            want,
            "the answers to {pairs:?} arrived within 3 s"
        );
    }
    drop(answerer);
    drop(asker);
}
