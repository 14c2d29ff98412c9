//! Paging through the sessions a caller may see.

use std::ops::Bound;
use std::sync::{Arc, PoisonError};

use super::super::caller::{Access, Caller};
use super::super::controller_session::SessionSummary;
use super::{DEFAULT_PAGE_SIZE, MAX_PAGE_SIZE, Page, SessionStore, lock};
use crate::error::Result;

impl SessionStore {
    /// The sessions `caller` may see, in id order after `page_token` (from
    /// a previous page of the same caller; empty for the first page).
    /// Sessions created or deleted between pages never make a page repeat
    /// or skip the others.
    pub fn list(&self, caller: &Caller, page_size: usize, page_token: &str) -> Result<Page> {
        let page_size = match page_size {
            0 => DEFAULT_PAGE_SIZE,
            n => n.min(MAX_PAGE_SIZE),
        };
        let scope = match caller {
            Caller::Anonymous => "",
            Caller::Named { name, .. } => name,
        };
        let after = if page_token.is_empty() {
            None
        } else {
            Some(self.page_tokens.check(scope, page_token)?)
        };
        let start = after.as_deref().map_or(Bound::Unbounded, Bound::Excluded);
        let visible = |id: &str| -> Option<SessionSummary> {
            let entry = self.sessions.get(id)?;
            let session = lock(entry.value());
            caller
                .may(Access::Read, session.owner())
                .then(|| session.summary())
        };
        let ids: Vec<Arc<str>> = {
            let index = self.index.read().unwrap_or_else(PoisonError::into_inner);
            let range = index.range::<str, _>((start, Bound::Unbounded)).cloned();
            // Everyone's sessions: the page and one more say it all. Only
            // the caller's: they are found by looking at each.
            if caller.sees_all() {
                range.take(page_size + 1).collect()
            } else {
                range.collect()
            }
        };
        let mut sessions = Vec::with_capacity(page_size.min(ids.len()));
        let mut more = false;
        for id in &ids {
            if let Some(summary) = visible(id) {
                if sessions.len() == page_size {
                    more = true;
                    break;
                }
                sessions.push(summary);
            }
        }
        let next_page_token = match (more, sessions.last()) {
            (true, Some(last)) => self.page_tokens.issue(scope, &last.id),
            _ => String::new(),
        };
        let total = if caller.sees_all() {
            self.len()
        } else {
            self.sessions
                .iter()
                .filter(|e| caller.may(Access::Read, lock(e.value()).owner()))
                .count()
        };
        Ok(Page {
            sessions,
            next_page_token,
            total,
        })
    }
}
