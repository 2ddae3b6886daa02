"""Shared helpers of the node tests: build and evaluate a small graph, check states and smoothness."""
from graph_engine import Evaluator, Graph, default_registry
from nodes.geometry.analysis import smoothness
from nodes.types import net_points

TOL = 1e-10


def run(nodes: dict, links=(), **ev_kw):
    """Build a graph of ``{id: (type_id, params)}`` with ``links``, evaluate everything."""
    g = Graph(default_registry())
    for nid, (tid, params) in nodes.items():
        g.add_node(tid, nid, params=params)
    for src, dst in links:
        g.link(src, dst)
    ev = Evaluator(g, **ev_kw)
    return ev, ev.evaluate()


def assert_error(state, *needles):
    """The state is an error whose text holds every needle and no traceback."""
    assert state.status == "error", state
    text = " ".join(state.messages)
    assert "Traceback" not in text
    for needle in needles:
        assert needle in text, (needle, text)


def assert_smooth(net, tol=TOL):
    """Planar stars, conoidal strips and C1 joins within ``tol``."""
    s = smoothness(net_points(net))
    assert max(s.values()) < tol, s
