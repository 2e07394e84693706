# Schema of the ft_bridge node's own parameters (values: config/nodes.yaml).
ft_bridge:
  diagnostics_every:
    type: integer
    unit: "1"
    description: Diagnostics every this many control periods (and soon after a counter changes).
    validation: {ge: 1}
