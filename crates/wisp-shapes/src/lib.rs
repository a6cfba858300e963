//! wisp-shapes — target shapes for boundary keyframes (work in progress).
