use std::time::Instant;

use super::*;
use skyhold_control::ControllerKind;

fn store(max_sessions: usize, idle_ttl: Option<Duration>) -> SessionStore {
    SessionStore::new(StoreConfig {
        max_sessions,
        idle_ttl,
        checkpoint_every: 1000,
        batch_threads: 1,
    })
}

fn cascade(id: &str) -> NewSession {
    NewSession {
        id: id.into(),
        kind: ControllerKind::Cascade,
        preset: String::new(),
        airframe: None,
    }
}

const ANYONE: &Caller = &Caller::Anonymous;

fn create(s: &SessionStore, id: &str) -> Result<SessionSummary> {
    s.create(ANYONE, cascade(id), |_| Vec::new())
}

#[test]
fn create_get_delete_and_limits() {
    let s = store(2, None);
    create(&s, "a").unwrap();
    assert_eq!(create(&s, "a"), Err(Error::SessionExists("a".into())));
    let chosen = create(&s, "").unwrap();
    assert!(chosen.id.starts_with("s-"));
    assert!(matches!(create(&s, "c"), Err(Error::ResourceExhausted(_))));
    assert!(matches!(
        create(&s, "bad id"),
        Err(Error::InvalidArgument(_))
    ));
    s.delete(ANYONE, "a").unwrap();
    assert_eq!(
        s.delete(ANYONE, "a"),
        Err(Error::SessionNotFound("a".into()))
    );
    assert_eq!(s.get(ANYONE, "a"), Err(Error::SessionNotFound("a".into())));
    create(&s, "c").unwrap();
    assert_eq!(s.len(), 2);
}

#[test]
fn pages_are_in_id_order_and_complete() {
    let s = store(100, None);
    for i in (0..25).rev() {
        create(&s, &format!("d{i:02}")).unwrap();
    }
    let (mut seen, mut token) = (Vec::new(), String::new());
    loop {
        let page = s.list(ANYONE, 10, &token).unwrap();
        assert_eq!(page.total, 25);
        seen.extend(page.sessions.into_iter().map(|p| p.id));
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
    }
    let expected: Vec<String> = (0..25).map(|i| format!("d{i:02}")).collect();
    assert_eq!(seen, expected);
}

#[test]
fn owners_see_and_touch_only_their_own_and_admins_list_and_delete_all() {
    let s = store(100, None);
    let (alice, bob) = (Caller::named("alice", false), Caller::named("bob", false));
    let ops = Caller::named("ops", true);
    for i in 0..5 {
        s.create(&alice, cascade(&format!("a{i}")), |_| Vec::new())
            .unwrap();
        s.create(&bob, cascade(&format!("b{i}")), |_| Vec::new())
            .unwrap();
    }
    let page = s.list(&alice, 2, "").unwrap();
    assert_eq!(page.total, 5);
    let next = s.list(&alice, 10, &page.next_page_token).unwrap();
    let ids: Vec<_> = page
        .sessions
        .iter()
        .chain(&next.sessions)
        .map(|p| p.id.clone())
        .collect();
    assert_eq!(ids, ["a0", "a1", "a2", "a3", "a4"]);
    assert!(s.list(&bob, 2, &page.next_page_token).is_err());
    assert_eq!(s.list(&ops, 100, "").unwrap().total, 10);
    assert!(matches!(s.get(&bob, "a0"), Err(Error::PermissionDenied(_))));
    assert!(matches!(
        s.step(&bob, "a0", 1, 0, Err(Error::invalid("x", "y"))),
        Err(Error::PermissionDenied(_))
    ));
    assert!(matches!(
        s.reset(&ops, "a0"),
        Err(Error::PermissionDenied(_))
    ));
    assert!(matches!(
        s.delete(&bob, "a0"),
        Err(Error::PermissionDenied(_))
    ));
    assert_eq!(s.get(&ops, "a0").unwrap().owner.as_deref(), Some("alice"));
    s.delete(&ops, "a0").unwrap();
    assert_eq!(s.len(), 9);
}

#[test]
fn eviction_removes_only_sessions_idle_past_the_ttl() {
    let s = store(10, Some(Duration::from_secs(60)));
    create(&s, "old").unwrap();
    let later = Instant::now() + Duration::from_secs(61);
    create(&s, "new").unwrap();
    assert_eq!(s.evict_idle(Instant::now()), 0);
    assert_eq!(s.evict_idle(later), 2);
    assert!(s.is_empty());
}
