# Schema of the admittance outer loop of the cascaded controller (values: config/controllers.yaml).
admittance:
  mass:
    type: double_array
    unit: kg
    description: Admittance mass M per world axis (Eq. 3.1).
    validation: {length: 3, gt: 0.0}
  damping:
    type: double_array
    unit: N s/m
    description: Admittance damping D per world axis (Eq. 3.1).
    validation: {length: 3, gt: 0.0}
  stiffness:
    type: double_array
    unit: N/m
    description: Admittance stiffness K per world axis (Eq. 3.1).
    validation: {length: 3, ge: 0.0}
